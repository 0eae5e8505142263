"""The `stiffgrip` command line (`cli.main`)."""

import os

# Before numpy loads (every command imports it): one OpenBLAS thread per process. OpenBLAS
# starts a worker per CPU, which spins after each call; the real-time rig runs several
# numpy processes at once (the session, the rig's devices, its bus, its cameras), and beside
# two busy processes on a 2-core machine those spinning workers kept the bus emulator off the
# CPU for 50-800 ms: 2 to 5 of 6 sessions failed on bus timeouts, against none of 6 with one
# thread. Every matrix here is tiny: a second BLAS thread never helped. A user's own setting
# stands. (The rig's child processes inherit it.)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
