"""`campaign.toml`: the reproducible alternative to ingest's command-line flags.

```toml
[campaign]
name = "hudson-july-2019"
scheduler = "tcp://10.0.0.5:8786"   # read the files on this Dask cluster (or "local:4"); --scheduler wins

[ingest]                       # every key optional; the defaults are the command line's
variables = ["temperature_c", "do_mg_l=NAMED_VALUE_FLOAT:DO"]
tolerance_s = 1.0
water = "fresh"                # or "sea"; or give the density itself:
water_density_kg_m3 = 1000.0
surface_pressure_hpa = 1013.25
position_topic = "/gps/fix"    # ROS 2 bags with several NavSatFix topics
time_offset_s = 1563285000.0   # DataFlash logs without GPS time: UTC at boot
csv_delimiter = "\t"           # survey CSVs: the field delimiter (default: chosen from the first lines)
jobs = 2
strict = false

[csv]                          # survey CSV columns by header name
time = "GPS Time"
lat = "Latitude"

[[sites]]
name = "north-bay"
folder = "north"               # relative to this file

[[vehicles]]
name = "rov1"
site = "north-bay"
files = ["north/rov1/**/*.tlog", "north/rov1/**/*.mcap"]   # globs relative to this file
```

Files named by a vehicle are that vehicle (its samples carry its name); every other log
under a site's folder (or, with no sites and no vehicles, under the campaign folder) is read
as ingest reads a folder. Site and vehicle names become folder and file names, so they are
names, never paths: letters, digits, `-`, `_` and `.`, starting with a letter or digit.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uwmarl_cli.errors import ConfigError, OptionError, read_toml

if TYPE_CHECKING:
    from uwmarl_cli.ingest import IngestOptions, IngestResult, Variable
    from uwmarl_cli.ingest.stage import ProgressCallback

CAMPAIGN_FILE = "campaign.toml"
#: A site's or vehicle's name: safe as one folder or file name on every system (no `/`, no `..`).
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
_INGEST_KEYS: dict[str, type | tuple[type, ...]] = {
    "variables": list,
    "variable": str,
    "tolerance_s": (int, float),
    "water": str,
    "water_density_kg_m3": (int, float),
    "surface_pressure_hpa": (int, float),
    "position_topic": str,
    "csv_delimiter": str,
    "csv_time_format": str,
    "csv_timezone": str,
    "time_offset_s": (int, float),
    "jobs": int,
    "strict": bool,
}
_TABLES = {"campaign", "ingest", "csv", "sites", "vehicles"}
#: The key of this file that sets each `IngestOptions` field (`csv_columns`: the `[csv]` table).
FIELD_KEYS = {
    **{key: f"ingest.{key}" for key in _INGEST_KEYS if key != "variable"},
    "csv_columns": "[csv]",
    "scheduler": "campaign.scheduler",
}


@dataclass(frozen=True)
class CampaignSite:
    """A place surveyed: its name and the folder of its logs."""

    name: str
    folder: Path | None


@dataclass(frozen=True)
class CampaignVehicle:
    """A vehicle of the campaign, the files it recorded and the site it worked."""

    name: str
    files: tuple[Path, ...]
    site: str | None = None


@dataclass(frozen=True)
class Campaign:
    """What to ingest and how: the inputs, the options, and which files are which vehicle."""

    inputs: tuple[Path, ...]
    options: IngestOptions
    name: str | None = None
    source: Path | None = None  # the campaign.toml, None when built from command-line flags
    sites: tuple[CampaignSite, ...] = ()
    vehicles: tuple[CampaignVehicle, ...] = ()

    @property
    def vehicle_names(self) -> dict[Path, str]:
        """Each file a vehicle names -> that vehicle's name."""
        return {f: v.name for v in self.vehicles for f in v.files}


def _fail(path: Path, key: str, problem: str) -> ConfigError:
    return ConfigError(f"{path}: {key}: {problem}")


def _refused(path: Path, key: str, exc: OptionError) -> ConfigError:
    """An option the file gave, refused, said at the key that gave it (`ingest.water: 'salty': …`)."""
    return _fail(path, key, f"{exc.value}: {exc.problem}")


def _typed(path: Path, key: str, value: Any, kind: type | tuple[type, ...]) -> Any:
    # bool is an int in Python; a flag given as 1 or a count given as true is a mistake.
    if isinstance(value, bool) != (kind is bool) or not isinstance(value, kind):
        names = " or ".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
        raise _fail(path, key, f"expected {names}, got {type(value).__name__} {value!r}")
    return value


def _table(path: Path, data: Mapping[str, Any], key: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise _fail(path, f"[{key}]", "must be a table")
    return value


def _named(path: Path, key: str, value: Any) -> str:
    name = _typed(path, key, value, str)
    if not _NAME.match(name) or ".." in name:
        raise _fail(
            path,
            key,
            f"{name!r} is not a name: use 1–64 letters, digits, '-', '_' or '.', starting with a letter or "
            "digit (it names a folder or file, so no '/', no '..')",
        )
    return name


def _array_of_tables(path: Path, data: Mapping[str, Any], key: str) -> list[dict[str, Any]]:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise _fail(path, f"[[{key}]]", "must be an array of tables")
    return value


def _options(path: Path, ingest: dict[str, Any], csv: dict[str, Any]) -> IngestOptions:
    from uwmarl_cli.ingest import IngestOptions, parse_variable
    from uwmarl_cli.ingest.csv_adapter import CSV_KEYS

    for key, value in ingest.items():
        if key not in _INGEST_KEYS:
            raise _fail(path, f"ingest.{key}", f"unknown key; expected one of {', '.join(_INGEST_KEYS)}")
        _typed(path, f"ingest.{key}", value, _INGEST_KEYS[key])
    if "variable" in ingest and "variables" in ingest:
        raise _fail(path, "ingest.variable", "give variable or variables, not both")
    texts = ingest.get("variables", [ingest["variable"]] if "variable" in ingest else ["temperature_c"])
    for i, text in enumerate(texts):
        _typed(path, f"ingest.variables[{i}]", text, str)
    for key, value in csv.items():
        if key not in CSV_KEYS:
            raise _fail(path, f"csv.{key}", f"unknown key; expected one of {', '.join(CSV_KEYS)}")
        _typed(path, f"csv.{key}", value, str)
    variables: list[Variable] = []
    for i, text in enumerate(texts):
        key = "ingest.variable" if "variable" in ingest else f"ingest.variables[{i}]"
        try:
            variables.append(parse_variable(text))
        except OptionError as exc:
            raise _refused(path, key, exc) from None
    kwargs = {k: ingest[k] for k in _INGEST_KEYS if k in ingest and k not in ("variables", "variable")}
    try:
        return IngestOptions(variables=tuple(variables), csv_columns=tuple(sorted(csv.items())), **kwargs)
    except OptionError as exc:
        # The options' fields are the table's keys (`variables` too: only an empty list is refused here).
        raise _refused(path, f"ingest.{exc.field}", exc) from None


def _globbed(path: Path, key: str, pattern: Any) -> list[Path]:
    _typed(path, key, pattern, str)
    if Path(pattern).is_absolute():
        raise _fail(path, key, f"{pattern!r} must be relative to the campaign file, so the campaign can move")
    found = sorted(p for p in path.parent.glob(pattern) if p.is_file())
    if not found:
        raise _fail(path, key, f"{pattern!r} matches no file under {path.parent}")
    return found


def load_campaign(path: Path) -> Campaign:
    """Read and validate a campaign file; every error names the file and the key.

    Raises:
        InputError: the file is missing or not TOML. ConfigError: a key is unknown or wrong.
    """
    if path.is_dir():
        path = path / CAMPAIGN_FILE
    data = read_toml(path, "campaign file")
    for key in data:
        if key not in _TABLES:
            raise _fail(path, key, f"unknown table; expected {', '.join(sorted(_TABLES))}")
    header = _table(path, data, "campaign")
    name = header.get("name")
    if name is not None:
        _typed(path, "campaign.name", name, str)
    options = _options(path, _table(path, data, "ingest"), _table(path, data, "csv"))
    if "scheduler" in header:
        from uwmarl_cli.cluster import parse_scheduler

        text = _typed(path, "campaign.scheduler", header["scheduler"], str)
        scheduler = parse_scheduler(text, f"{path}: campaign.scheduler")
        options = replace(options, scheduler=scheduler)

    sites: list[CampaignSite] = []
    for i, raw in enumerate(_array_of_tables(path, data, "sites")):
        where = f"sites[{i}]"
        if set(raw) - {"name", "folder"}:
            raise _fail(
                path, where, f"unknown key(s) {sorted(set(raw) - {'name', 'folder'})}; expected name, folder"
            )
        site_name = _named(path, f"{where}.name", raw.get("name"))
        folder = None
        if "folder" in raw:
            folder = path.parent / _typed(path, f"{where}.folder", raw["folder"], str)
            if not folder.is_dir():
                raise _fail(path, f"{where}.folder", f"{folder} is not a folder")
        sites.append(CampaignSite(site_name, folder))
    site_names = [s.name for s in sites]
    if len(set(site_names)) != len(site_names):
        raise _fail(path, "sites", "site names must be unique")

    vehicles: list[CampaignVehicle] = []
    claimed: dict[Path, str] = {}
    for i, raw in enumerate(_array_of_tables(path, data, "vehicles")):
        where = f"vehicles[{i}]"
        if set(raw) - {"name", "files", "site"}:
            raise _fail(
                path,
                where,
                f"unknown key(s) {sorted(set(raw) - {'name', 'files', 'site'})}; expected name, files, site",
            )
        vehicle_name = _named(path, f"{where}.name", raw.get("name"))
        site = raw.get("site")
        if site is not None and site not in site_names:
            raise _fail(
                path, f"{where}.site", f"{site!r} is not a site ({', '.join(site_names) or 'none defined'})"
            )
        patterns = _typed(path, f"{where}.files", raw.get("files"), list)
        files: list[Path] = []
        for j, pattern in enumerate(patterns):
            for found in _globbed(path, f"{where}.files[{j}]", pattern):
                owner = claimed.setdefault(found.resolve(), vehicle_name)
                if owner != vehicle_name:
                    raise _fail(path, f"{where}.files[{j}]", f"{found} already belongs to vehicle {owner!r}")
                files.append(found)
        vehicles.append(CampaignVehicle(vehicle_name, tuple(dict.fromkeys(files)), site))
    if len({v.name for v in vehicles}) != len(vehicles):
        raise _fail(path, "vehicles", "vehicle names must be unique")

    inputs = [s.folder for s in sites if s.folder is not None] + [f for v in vehicles for f in v.files]
    return Campaign(
        inputs=tuple(dict.fromkeys(inputs or [path.parent])),
        options=options,
        name=name,
        source=path,
        sites=tuple(sites),
        vehicles=tuple(vehicles),
    )


def ingest_campaign(
    campaign: Campaign, output: Path, progress: ProgressCallback | None = None
) -> IngestResult:
    """Ingest a campaign (from a file or from flags) into `output`; see `uwmarl_cli.ingest.ingest`."""
    from uwmarl_cli.ingest import ingest

    return ingest(list(campaign.inputs), output, campaign.options, progress, campaign.vehicle_names)
