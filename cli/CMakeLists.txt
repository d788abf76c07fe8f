# Command-line tools: optrack (engine and simulation without the server) and optrack-solver
# (the crash-isolated Ipopt child process the server's workers spawn).
