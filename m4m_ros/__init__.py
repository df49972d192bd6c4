"""m4m_ros: the ROS 2 Jazzy node suite around `m4m_core` (nodes, conversions, bags, bring-up)."""
