"""The trained artifacts that ship with skillgraph, located wherever a command runs.

Every default that points at a shipped file comes from here, so ``skillgraph run`` or
``skillgraph-eval`` started from any folder finds the same skills and agents (a path
relative to the working directory only worked from the repository's root).
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parent
SKILLS_DIR = ROOT / "skills"  # the seven GMM skills, <slug>.json
SAC_N_GMM_AGENT = ROOT / "sac_n_gmm" / "agent"  # the shipped SAC-N-GMM refiner
KITCHEN_SAC_N_GMM_AGENT = ROOT / "kitchen" / "sac_n_gmm" / "agent"  # the kitchen's SAC-N-GMM refiner
SAC_Q_AGENT = ROOT / "sac_q" / "agent"  # the shipped SAC-Q stacking agent
SAC_Q_ASSEMBLY_AGENT = ROOT / "sac_q_assembly" / "agent"  # the shipped SAC-Q gear-assembly agent
# The demonstrations the skills were fitted from: in a checkout (or an editable install)
# they sit next to policies/ in recordings/demos; a wheel does not carry them.
DEMOS_DIR = ROOT.parent / "recordings" / "demos"
# Demonstrations from where the other skills end and from anywhere above the desk: the
# shipped skills are fitted from both folders (skillgraph-fit --all).
TRANSITION_DEMOS_DIR = ROOT.parent / "recordings" / "demos_transitions"
KITCHEN_DEMOS_DIR = ROOT.parent / "recordings" / "demos_kitchen"  # graph bags of the kitchen's experts


def skills_dir(scene: str) -> Path:
    """A scene's shipped skills: the tabletop's in ``skills``, any other's in ``<scene>/skills``."""
    return SKILLS_DIR if scene == "tabletop" else ROOT / scene / "skills"
