#pragma once
// Loading the modules that hold heavy third-party libraries (liboptrack_ipopt.so for the
// collocation, liboptrack_bullet.so for the simulation; docs/architecture.md §1): a program
// links neither library, and loads a module only when it first needs it, so that commands
// which never solve a collocation or simulate do not pay for loading those libraries at
// start-up (`optrack --help`, reachability solves, optrackd before its first session).
#include <string>

namespace optrack::engine {

/// The symbol `entry` of the shared object `file`, loaded (once per process; never unloaded)
/// from the running executable's directory, else from wherever the dynamic loader finds it.
/// Null, with `error` saying why, when it cannot be loaded or has no such symbol.
void* load_module_entry(const char* file, const char* entry, std::string& error);

}  // namespace optrack::engine
