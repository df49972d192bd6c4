# sim_validator: ~/validate, PyBullet simulation of candidates (m4m_ros/nodes/sim_validator.py).
# Several instances: m4m_bringup --nodes sim_validator*2 (names sim_validator_1, _2).
# constraints.* = m4m_core.sim.constraints.ConstraintOptions, execution.* = ExecutionOptions.
sim_validator:
  ros__parameters:
    execution.settle_duration: 2.0          # s after each trajectory
    execution.min_push_displacement: 0.01   # m, a valid push moves its object more
    execution.maximal_coordinates: true     # objects as rigid bodies; false: the reference's multibodies
