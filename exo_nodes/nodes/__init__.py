"""The executables, one module per node (``python -m exo_nodes.nodes.<name>``; ``ros2 run exo_nodes
<name>``).

Started so, the process answers SIGINT/SIGTERM from here on, while the node module imports rclpy, NumPy
and the solver (``exo_nodes.runtime.startup.install_early_handlers``: exit status 0, one line on stderr);
importing this package otherwise changes no signal handler."""

from exo_nodes.runtime import startup as _startup

if _startup.started_as_node():
    _startup.install_early_handlers()
