# m4m on a full ROS 2 Jazzy install: builds m4m_msgs and m4m_ros with colcon and runs the tests.
#
#   docker build -f docker/Dockerfile -t m4m .        (from the repository root)
#   docker run --rm m4m                               (runs the test suite)
#   docker run --rm -it m4m bash                      (a shell with the workspace sourced)
#
# Needs a Docker engine; the development machines of this project have none, so this image is
# not built in CI (see docker/README.md).
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# ROS packages from apt (test_msgs for the tests); Python build tools for the pip dependencies.
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-venv python3-pip python3-dev g++ cmake \
        ros-jazzy-test-msgs ros-jazzy-visualization-msgs ros-jazzy-std-srvs \
    && rm -rf /var/lib/apt/lists/*

# A virtualenv that still sees the system ROS Python packages (rclpy, messages). Noble's system
# Python is "externally managed" (PEP 668), so pip goes into the venv. Do not upgrade
# setuptools here: colcon's symlink installs break with setuptools >= 80.
RUN python3 -m venv --system-site-packages /opt/venv
ENV PATH=/opt/venv/bin:$PATH

WORKDIR /ws/src/m4m
# Dependencies first, for layer caching: the pins come from pyproject.toml.
COPY pyproject.toml requirements-ros.txt ./
RUN python - <<'PY' > /tmp/requirements.txt
import tomllib
project = tomllib.load(open('pyproject.toml', 'rb'))['project']
print('\n'.join(project['dependencies'] + project['optional-dependencies']['dev']))
print('rosbags==0.11.9')
PY
RUN pip install --no-cache-dir -r /tmp/requirements.txt

COPY . .
# colcon builds both ROS packages: m4m_msgs (ament_cmake, m4m_msgs_py/; named as its own base
# path because colcon does not look for packages nested inside a package) and m4m_ros (the
# repository root: package.xml + setup.py shim). m4m_core is installed into the venv as well
# so that the tests and the m4m command find it.
WORKDIR /ws
RUN source /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths src/m4m src/m4m/m4m_msgs_py --packages-select m4m_msgs m4m_ros \
    && pip install --no-cache-dir --no-deps -e src/m4m

COPY docker/entrypoint.sh /entrypoint.sh
RUN chmod +x /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash", "-c", "cd /ws/src/m4m && python -m pytest -q test"]
