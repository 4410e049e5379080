"""Test helpers shared by the tuning-job tests: a job file written into a test's folder,
and the sections the tiny jobs share (short flights, a wind batch of a few flights)."""

from jaxquad import tuning

# the tiny jobs' winds: 2 mean speeds x 2 training gust seeds, 1 held-out seed
TINY_WIND = """[wind]
mean_speeds = [0.0, 5.0]
train_seeds = [0, 1]
heldout_seeds = [50]
"""


def tiny_config(duration=1.0) -> str:
    """A [config] table: ``duration`` [s] at dt = 0.01."""
    return f"[config]\nduration = {duration}\ndt = 0.01\n"


def write_job(tmp_path, text, name="job.toml") -> str:
    """The job file ``tmp_path / name`` holding ``text``; its path."""
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def make_job(tmp_path, text, name="job.toml"):
    """The :class:`jaxquad.tuning.Job` of ``text``, read from a file like any job."""
    return tuning.load_job(write_job(tmp_path, text, name))
