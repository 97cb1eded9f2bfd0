"""campaign.toml: sites, vehicles by glob, options; every mistake named by file and key."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from uwmarl_cli.campaign import ingest_campaign, load_campaign
from uwmarl_cli.cli import app
from uwmarl_cli.errors import ConfigError, InputError
from uwmarl_cli.ingest.samples import GRAVITY_M_S2
from uwmarl_cli.mavlink.writer import Message, write_tlog

T0_US = 1_563_285_600_000_000


def _tlog(path: Path, n: int = 20, lat0: int = 405_200_000) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    records = []
    for k in range(n):
        t = T0_US + k * 250_000
        records.append((t, Message("GLOBAL_POSITION_INT", {"lat": lat0 + 10 * k, "lon": -745_300_000})))
        records.append((t + 10, Message("SCALED_PRESSURE2", {"press_abs": 1000.0 + k, "temperature": 1300})))
    write_tlog(path, records)


def _campaign(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    return path


GOOD = """
[campaign]
name = "hudson"

[ingest]
variables = ["temperature_c"]
water_density_kg_m3 = 1020.0
tolerance_s = 0.5

[[sites]]
name = "north"
folder = "north"

[[vehicles]]
name = "rov1"
site = "north"
files = ["north/rov1/*.tlog"]

[[vehicles]]
name = "rov2"
files = ["north/rov2/*.tlog"]
"""


def test_vehicles_take_their_names_and_options_apply(tmp_path: Path) -> None:
    _tlog(tmp_path / "north" / "rov1" / "a.tlog")
    _tlog(tmp_path / "north" / "rov1" / "b.tlog", lat0=405_300_000)  # same id, elsewhere, same time
    _tlog(tmp_path / "north" / "rov2" / "c.tlog", lat0=406_000_000)
    _tlog(tmp_path / "north" / "loose.tlog", lat0=407_000_000)
    campaign = load_campaign(_campaign(tmp_path, GOOD))
    assert campaign.name == "hudson"
    assert campaign.options.density_kg_m3 == 1020.0
    assert [v.site for v in campaign.vehicles] == ["north", None]
    result = ingest_campaign(campaign, tmp_path / "out")
    counts = result.samples["vehicle"].value_counts().to_dict()
    assert counts["rov2"] == 20
    assert counts["sys1@loose.tlog"] == 20
    assert counts["rov1"] == 20 and counts["sys1@b.tlog"] == 20  # rov1's two files disagree: kept apart
    depth = result.samples.loc[result.samples["vehicle"] == "rov2", "depth_m"].iloc[-1]
    assert depth == pytest.approx(19 * 100.0 / (1020.0 * GRAVITY_M_S2))
    # Paths in the manifest are relative to the inputs' common folder (here the site's).
    assert result.report["parameters"]["vehicles"]["rov2/c.tlog"] == "rov2"
    assert len(result.report["files"]) == 4


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[ingest]\nwater = 3\n", r"campaign\.toml: ingest\.water: expected str, got int 3"),
        ("[ingest]\njobs = true\n", r"ingest\.jobs: expected int, got bool True"),
        ("[ingest]\ncolour = 'red'\n", r"ingest\.colour: unknown key; expected one of variables, variable"),
        (
            "[ingest]\nwater = 'salty'\n",
            r"campaign\.toml: ingest\.water: 'salty': expected one of fresh, sea$",
        ),
        (
            "[ingest]\nwater_density_kg_m3 = 10.0\n",
            r"campaign\.toml: ingest\.water_density_kg_m3: 10\.0: expected 900–1100",
        ),
        (
            "[ingest]\nvariables = ['temperature_c', 'Bad Name=X']\n",
            r"campaign\.toml: ingest\.variables\[1\]: 'Bad Name=X': expected temperature_c, SOURCE or",
        ),
        (
            "[ingest]\nvariable = 'lat_deg=X'\n",
            r"campaign\.toml: ingest\.variable: 'lat_deg=X': lat_deg is a column of the samples table itself",
        ),
        ("[ingest]\nvariables = []\n", r"campaign\.toml: ingest\.variables: \(\): at least one variable"),
        (
            "[csv]\nwhen = 'Time'\n",
            r"csv\.when: unknown key; expected one of time, date, lat, lon, depth, vehicle",
        ),
        ("[mission]\n", r"campaign\.toml: mission: unknown table"),
        (
            "[[vehicles]]\nname = 'a'\nfiles = ['*.bin']\n",
            r"vehicles\[0\]\.files\[0\]: '\*\.bin' matches no file",
        ),
        (
            "[[vehicles]]\nname = 'a'\nsite = 'x'\nfiles = []\n",
            r"vehicles\[0\]\.site: 'x' is not a site \(none defined\)",
        ),
        ("[[vehicles]]\nname = 'a'\nfiles = '*.tlog'\n", r"vehicles\[0\]\.files: expected list, got str"),
        ("[[vehicles]]\nname = 'a'\nfiles = ['/abs/*.tlog']\n", r"must be relative to the campaign file"),
        (
            "[[vehicles]]\nname = 'a'\nfiles = ['x/*.tlog']\n[[vehicles]]\nname = 'b'\nfiles = ['x/a.tlog']\n",
            r"vehicles\[1\]\.files\[0\]: .*a\.tlog already belongs to vehicle 'a'",
        ),
        ("[[sites]]\nname = 's'\nfolder = 'nowhere'\n", r"sites\[0\]\.folder: .*nowhere is not a folder"),
        ("[[sites]]\nname = 's'\n[[sites]]\nname = 's'\n", r"sites: site names must be unique"),
        ("[ingest\n", r"campaign\.toml: not valid TOML"),
        *(
            (f"[[sites]]\nname = {name!r}\n", rf"sites\[0\]\.name: {re.escape(repr(name))} is not a name")
            for name in (
                "../victim",
                "/tmp/elsewhere",
                "",
                ".",
                "..",
                "a/b",
                "a..b",
                "-rf",
                "x" * 65,
                "caf\u00e9",
            )
        ),
        (
            "[[vehicles]]\nname = '../rov'\nfiles = ['x/*.tlog']\n",
            r"vehicles\[0\]\.name: '\.\./rov' is not a name",
        ),
        ("[ingest]\ntolerance_s = inf\n", r"campaign\.toml: ingest\.tolerance_s: inf: must be more than 0"),
        (
            "[ingest]\nsurface_pressure_hpa = nan\n",
            r"campaign\.toml: ingest\.surface_pressure_hpa: nan: expected 500–1100 hPa",
        ),
        (
            "[ingest]\ncsv_delimiter = ';;'\n",
            r"campaign\.toml: ingest\.csv_delimiter: ';;': expected one character",
        ),
    ],
)
def test_mistakes_are_named_by_file_and_key(tmp_path: Path, text: str, message: str) -> None:
    _tlog(tmp_path / "x" / "a.tlog")
    path = _campaign(tmp_path, text)
    with pytest.raises((ConfigError, InputError), match=message):
        load_campaign(path)


def test_a_missing_campaign_file_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"campaign\.toml: no such campaign file"):
        load_campaign(tmp_path)


def test_cli_ingests_a_campaign_file_and_refuses_flags_beside_it(tmp_path: Path, cli: Any) -> None:
    _tlog(tmp_path / "north" / "rov1" / "a.tlog")
    _tlog(tmp_path / "north" / "rov2" / "c.tlog", lat0=406_000_000)
    path = _campaign(tmp_path, GOOD)
    ok = cli.invoke(app, ["ingest", str(path), "-o", str(tmp_path / "out"), "--jobs", "2"])
    assert ok.exit_code == 0, ok.stderr
    assert "40 samples from 2 of 2 file(s)" in ok.stdout
    assert "rov1: 20 samples" in ok.stdout
    bad = cli.invoke(app, ["ingest", str(path), "-o", str(tmp_path / "out2"), "--water", "sea"])
    assert bad.exit_code == 1
    assert (
        "campaign.toml: give ingest options in the campaign file, not also on the command line" in bad.stderr
    )


def test_cli_names_a_refused_option_of_a_campaign_file_by_its_key_not_a_flag(
    tmp_path: Path, cli: Any
) -> None:
    _tlog(tmp_path / "x" / "a.tlog")
    path = _campaign(tmp_path, "[ingest]\nwater = 'salty'\n")
    for command in (["ingest", str(path)], ["run", "--campaign", str(path)]):
        result = cli.invoke(app, [*command, "-o", str(tmp_path / "out")])
        assert result.exit_code == 1
        assert result.stderr == f"error: {path}: ingest.water: 'salty': expected one of fresh, sea\n"
    assert not (tmp_path / "out").exists()
