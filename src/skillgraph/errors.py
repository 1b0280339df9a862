"""Exception types: each says what was wrong and where."""

from __future__ import annotations


class SkillgraphError(Exception):
    """Base class of every error the project raises on purpose."""


class PoseTargetError(SkillgraphError, ValueError):
    """A pose target that cannot be executed (NaN/inf, zero or malformed quaternion)."""


class UnknownSkillError(SkillgraphError, KeyError):
    """A skill id or name that is not one of the seven skills."""

    def __str__(self) -> str:  # KeyError would otherwise print the repr of the message
        return str(self.args[0]) if self.args else "unknown skill"


class SeedError(SkillgraphError, ValueError):
    """A seed that is not a non-negative integer below 2**63."""


class OutputExistsError(SkillgraphError, FileExistsError):
    """An output path exists and overwriting was not asked for."""


class BagError(SkillgraphError):
    """A bag that cannot be read or lacks what the reader needs; names the bag."""


class ChunkSizeError(BagError):
    """An MCAP chunk that declares, or decompresses to, more than the readers may hold (a decompression
    bomb, or a size that lies); names the file and the chunk."""


class SceneStateError(SkillgraphError, ValueError):
    """A scene state outside the articulations' ranges."""


class DeltaError(SkillgraphError, ValueError):
    """A parameter delta that cannot be applied or parsed: wrong length or layout, NaN/inf, out of bounds."""


class CheckpointError(SkillgraphError, ValueError):
    """A checkpoint that does not fit this agent (dimensions, format) or is damaged; names what differs."""


class AssetError(SkillgraphError):
    """A file shipped inside the package (a vendored script) that is missing or not the one recorded; names it."""
