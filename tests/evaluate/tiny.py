"""A tiny scenario for the tests: a 6 m x 4 m pond, two vehicles, one or two patches."""

from __future__ import annotations

from pathlib import Path

TINY = """
title = "A 6 m x 4 m test pond"

[region]
centre_lat_deg = 40.5
centre_lon_deg = -74.5
width_m = 6.0
height_m = 4.0
rows = 2
cols = 3

[water]
base_c = 25.0
east_gradient_c_per_m = 0.02
north_gradient_c_per_m = -0.01
sensor_noise_c = 0.01

[patches]
count = [1, 2]
radius_m = [0.7, 1.1]
std_c = [0.06, 0.12]
anomaly_c = [-0.1, 0.1]

[positioning]
gps_std_m = 0.05
dvl_drift_m_per_sqrt_s = 0.002

[survey]
lane_spacing_m = 2.0
sensor_rate_hz = 4.0

[evaluation]
truth_cells = 24
estimator_bin_m = 0.5

[[vehicles]]
id = "sys1"
sysid = 1
position = "gps"
depth_m = 0.2
start_east_m = -3.0
start_north_m = -2.2
cruise_speed_m_s = 0.4
hold_s = 3.0

[[vehicles]]
id = "sys2"
sysid = 2
position = "dvl"
depth_m = 1.0
start_east_m = 3.0
start_north_m = -2.2
cruise_speed_m_s = 0.4
hold_s = 3.0
"""


def tiny_scenario(folder: Path, text: str = TINY, name: str = "tiny") -> Path:
    """Write the tiny scenario (or `text`) as `folder/<name>.toml` and return its path."""
    path = folder / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path
