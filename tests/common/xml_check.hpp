#pragma once
// Whether a document is well-formed XML, checked by Debian's Python (xml.dom.minidom) on a
// temporary file: for the SVG figures (plot/).
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "temp_dir.hpp"

namespace optrack::testing {

inline bool parses_as_xml(const std::string& document) {
  const auto dir = temp_dir("xml");
  const auto file = dir / "document.xml";
  std::ofstream(file) << document;
  const std::string cmd =
      "/usr/bin/python3 -c 'import sys, xml.dom.minidom; xml.dom.minidom.parse(sys.argv[1])' " + file.string();
  const int rc = std::system(cmd.c_str());
  std::filesystem::remove_all(dir);
  return rc == 0;
}

}  // namespace optrack::testing
