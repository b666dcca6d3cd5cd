"""The MuJoCo robot (extra ``mujoco``), its validation and identification."""
