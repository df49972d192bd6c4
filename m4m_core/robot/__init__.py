"""The PR2: joint data, kinematics (FK, IK) and the arm's collision model."""
