#pragma once
// Process-wide guard for Ipopt lifecycles. Debian 12's Ipopt 3.11.9 with sequential
// MUMPS 5.5.1 is not safe for overlapping solves: four threads each owning their own
// IpoptApplication and TNLP crashed within a second ("PB allocation in DMUMPS_LOAD_INIT",
// MPI_ABORT), also when only Initialize or only OptimizeTNLP was serialised; serialising the
// whole lifecycle ran 5 x 240 solves cleanly (docs/method.md §2.8, measured). So every use
// of Ipopt in this process — IpoptApplication creation, Initialize, OptimizeTNLP and the
// destruction of the application and TNLP SmartPtrs — must hold this one mutex.
// The server additionally isolates solves in a child process (docs/architecture.md §6), because
// MUMPS' fatal errors abort the whole process.
#include <mutex>

namespace optrack::engine::internal {

/// The single mutex (a function-local static, constructed on first use, thread-safe since
/// C++11; defined in collocation.cpp).
std::mutex& ipopt_lifecycle_mutex();

}  // namespace optrack::engine::internal
