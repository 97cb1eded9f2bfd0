"""The one compiled part: the tlog frame scanner (C, since numba's start-up would dominate `uwmarl ingest`)."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "uwmarl_cli.mavlink._cscan",
            ["uwmarl_cli/mavlink/_cscan.c"],
            extra_compile_args=["-O3", "-std=c99"],
        )
    ]
)
