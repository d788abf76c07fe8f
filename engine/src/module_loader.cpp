#include "optrack/engine/module_loader.hpp"

#include <dlfcn.h>

#include <filesystem>
#include <system_error>

namespace optrack::engine {

void* load_module_entry(const char* file, const char* entry, std::string& error) {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  void* handle = nullptr;
  if (!ec) handle = dlopen((exe.parent_path() / file).c_str(), RTLD_NOW | RTLD_LOCAL);
  if (handle == nullptr) handle = dlopen(file, RTLD_NOW | RTLD_LOCAL);
  if (handle == nullptr) {
    const char* e = dlerror();
    error = e ? e : std::string("cannot load ") + file;
    return nullptr;
  }
  void* symbol = dlsym(handle, entry);
  if (symbol == nullptr) error = std::string(file) + " has no " + entry;
  return symbol;
}

}  // namespace optrack::engine
