# rosdep keys of exo_nodes' Python dependencies that ros/rosdistro's rosdep/python.yaml does not resolve
# on Ubuntu noble (read at rosdistro commit 000730dc5f916eb05b15d3f183bd1c17bf1b4722): numba (its key
# python3-numba has entries for bionic and focal only, and exo needs numba >= 0.68.1), mcap,
# mcap-ros2-support and threadpoolctl (no keys). Each installs from PyPI, pinned as in pyproject.toml.
# Installed to <prefix>/share/exo_nodes/rosdep/exo_nodes.yaml; to use it (docs/usage.md):
#   echo "yaml file://<prefix>/share/exo_nodes/rosdep/exo_nodes.yaml" | \
#     sudo tee /etc/ros/rosdep/sources.list.d/50-exo-nodes.list && rosdep update
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mcap-ros2-support-pip:
  debian:
    pip:
      packages: [mcap-ros2-support]
  ubuntu:
    pip:
      packages: [mcap-ros2-support]
python3-numba-pip:
  debian:
    pip:
      packages: ["numba>=0.68.1,<0.69"]
  ubuntu:
    pip:
      packages: ["numba>=0.68.1,<0.69"]
python3-threadpoolctl-pip:
  debian:
    pip:
      packages: ["threadpoolctl>=3.1"]
  ubuntu:
    pip:
      packages: ["threadpoolctl>=3.1"]
