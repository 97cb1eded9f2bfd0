"""Synthetic BlueROV2 surveys: lawnmower tracks over a water-temperature field, as ArduSub telemetry.

Everything here is made up, on purpose and reproducibly: a seeded `numpy.random.Generator`
drives every random number and no clock is read, so the same seed gives the same bytes. The
bundled sample campaign (`write_sample_campaign`) models two July-2019 sites of the UW-MARL
paper; `write_benchmark_tlog` writes one long log for speed measurements.

Local coordinates are metres east and north of a site's region centre. Grid cells follow the
project's orientation: row 0 is the north edge, column 0 the west edge.

The parts: `geo` (local metres and lat/lon), `water` (the temperature field), `dives` (sites,
vehicles and their tracks), `telemetry` (a dive's ArduSub message streams), `damage` (a tlog
damaged on purpose), `blueos` (the dives as BlueOS MCAP) and `campaign` (the bundled sample
campaign's files and truth, and the benchmark log).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uwmarl_cli.synth.blueos import BLUEOS_SITES, blueos_records
    from uwmarl_cli.synth.campaign import sample_campaign, write_benchmark_tlog, write_sample_campaign
    from uwmarl_cli.synth.damage import Damage, damage_tlog
    from uwmarl_cli.synth.dives import SITES, SimSite, SimVehicle, Track, lawnmower_waypoints
    from uwmarl_cli.synth.geo import latlon_to_local, local_to_latlon
    from uwmarl_cli.synth.telemetry import SimSurvey, bar30_pressure_hpa, simulate_survey
    from uwmarl_cli.synth.water import Patch, TemperatureField
else:
    from uwmarl_cli._lazy import exports

    __getattr__, __dir__ = exports(__name__, __file__)

__all__ = [
    "BLUEOS_SITES",
    "SITES",
    "Damage",
    "Patch",
    "SimSite",
    "SimSurvey",
    "SimVehicle",
    "TemperatureField",
    "Track",
    "bar30_pressure_hpa",
    "blueos_records",
    "damage_tlog",
    "latlon_to_local",
    "lawnmower_waypoints",
    "local_to_latlon",
    "sample_campaign",
    "simulate_survey",
    "write_benchmark_tlog",
    "write_sample_campaign",
]
