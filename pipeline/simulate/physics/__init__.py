"""The task scene in MuJoCo: the VP6242 from the project's URDF, a 2F-85 gripper, cubes and
the platform/hoop, with contact and friction (docs/simulation.md, "Physics world")."""
