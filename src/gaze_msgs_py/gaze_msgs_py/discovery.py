"""DDS discovery of the suite's processes: a dead node leaves the ROS graph within seconds.

A node killed with SIGKILL never says goodbye: the others keep it in their graph until its DDS
participant's lease runs out, 20 s by Fast DDS's default. Meanwhile a driver counts a controller
started again in its place as a second commander (0 A), and a driver started again takes the
dead one for another driver. The suite's processes therefore run with a participant lease of
PARTICIPANT_LEASE (announced every 0.5 s: six announcements must be missed in a row, i.e. a
process starved for that long, before a live one is taken for dead), set by a Fast DDS XML
profile that every child process we start loads. QoS, and so every stock tool's compatibility,
stay as they are. Another rmw ignores the profile. A user's own profile file is left alone.
"""

from __future__ import annotations

from collections.abc import MutableMapping
from pathlib import Path

PARTICIPANT_LEASE = 3.0  # [s], the profile's leaseDuration
PROFILES = Path(__file__).with_name("fastdds_profiles.xml")
# Fast DDS 2 (ROS 2 Jazzy) reads the first, Fast DDS 3 the second.
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def use_short_lease(env: MutableMapping[str, str]) -> None:
    """Make the processes started with `env` load the suite's profile, unless it names a profile file already."""
    if not any(env.get(name) for name in PROFILE_VARIABLES):
        env.update({name: str(PROFILES) for name in PROFILE_VARIABLES})
