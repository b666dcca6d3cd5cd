"""Use the controller in your own loop (what a real robot's control thread would do).

Run: ``python examples/robot_loop.py``. Replace ``plant.advance`` with your motor
interface and the true state with your state estimate.
"""

import numpy as np

from omnihinf import AnalyticPlant, HInfController, OmniModel, RobotParams, get_reference
from omnihinf.sim.metrics import rmse

params = RobotParams(M=8.0, J=0.25)  # your robot (or RobotParams.from_toml("robot.toml"))
dt = 1e-3
controller = HInfController(OmniModel(params), dt=dt)  # default tuning for this robot and dt
plant = AnalyticPlant(OmniModel(params))  # stand-in for the real robot
ref = get_reference("path2")

x = plant.reset(ref.initial_state())
log_x, log_ref = [], []
for k in range(int(5.0 / dt)):
    t = k * dt
    x_ref, dx_ref = ref.sample(t)
    u = controller.step(t, x, x_ref, dx_ref)  # motor torques, N m
    u = np.clip(u, -params.u_max, params.u_max)
    controller.applied(u)  # the next linearisation point is what the motors did
    log_x.append(x)
    log_ref.append(x_ref)
    x = plant.advance(u, dt)

print("RMSE x1..x6:", " ".join(f"{v:.2e}" for v in rmse(np.array(log_x), np.array(log_ref))))
print("Riccati fallbacks:", controller.stats.fallbacks)
