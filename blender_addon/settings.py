"""What a lip-sync job is asked to do (Settings) and the one error type the UI shows (LipSyncError)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

from visemenet_core.keys.reduce import DEFAULT_DENSITY, DENSITIES


class LipSyncError(Exception):
    """A user-facing problem; the message says what to do."""


@dataclass(frozen=True)
class Settings:
    template: str = "AUTO"           # a rig template name, or AUTO (detect from shape-key names)
    strength: float = 1.0            # gain on every mouth control
    ja_gain: float = 1.0             # jaw style gain
    li_gain: float = 1.0             # lip style gain
    # the default Key Density: pose keys (onset, apex, release), and their max deviation (0-1)
    tolerance: float = DENSITIES[DEFAULT_DENSITY].tolerance
    poses: bool = DENSITIES[DEFAULT_DENSITY].poses
    frame_offset: int = 0            # scene frames added to every key
    use_drivers: bool = False        # key a controller's custom properties, drive the shape keys
    animation_path: str = ""         # precomputed Animation JSON instead of the neural engine
    model: Optional[str] = None      # a model .json instead of the bundled one
    extend_range: bool = True        # move the scene's end to the last key when they run past it
    channel: Optional[int] = None    # which channel of a multi-channel sound (0 left, 1 right);
                                     # None: the mix (one channel instead if the mix cancels)
    template_file: str = ""          # a rig template .json used instead of `template` (batch CLI)
    # the panel's mapping table (rigs.MapRow tuples) and the template its rows belong to;
    # None: key what `template` / `template_file` match on the rig's names
    mapping: Optional[Tuple] = None
    mapping_template: str = ""

    @classmethod
    def for_density(cls, density: str, **kw) -> "Settings":
        """Settings with the tolerance and key mode of a keys.reduce.DENSITIES preset."""
        d = DENSITIES[density]
        return cls(tolerance=d.tolerance, poses=d.poses, **kw)
