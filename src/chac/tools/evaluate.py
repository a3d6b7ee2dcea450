"""Greedy evaluation of a saved policy, optionally recorded to a video with goal and subgoal markers."""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import glob
import io
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from chac.config import ConfigError, check_seed
from chac.envs import make_hac_env
from chac.errors import RunFault
from chac.training import checkpoint
from chac.training.build import build_hierarchy
from chac.training.devices import resolve_device
from chac.training.progress import format_duration
from chac.training.resources import available_memory
from chac.training.run_dir import check_compatible, check_finite_weights, checkpoint_fits, load_run_config
from chac.training.seeding import test_seed


@dataclass
class EvalResult:
    success_rate: float
    episodes: int
    epoch: int
    """The training epoch whose policy was evaluated."""
    recorded_test_success: float
    """The test success that epoch recorded during training (for the same seed and episodes)."""
    video: Path | None = None


def evaluate(
    run_dir: str | Path,
    which: str = "best",
    episodes: int | None = None,
    seed: int | None = None,
    video: str | Path | None = None,
    device: str = "cpu",
    fps: int = 25,
) -> EvalResult:
    """Run greedy episodes with the ``best`` or ``latest`` policy of a run.

    With the run's own seed and its number of test episodes, the episodes are exactly those the
    checkpoint's epoch was tested on during training, so the success rate equals the recorded one.
    """
    run_dir = Path(run_dir)
    if which not in (checkpoint.BEST.removesuffix(".pt"), checkpoint.LATEST.removesuffix(".pt")):
        raise ConfigError(f"--checkpoint must be best or latest, got {which!r}")
    if seed is not None:
        check_seed(seed, "--seed")
    if not 1 <= fps <= 240:
        raise ConfigError(f"--fps must be 1 to 240, got {fps}")
    config = load_run_config(run_dir)
    config = dataclasses.replace(config, device=device)
    state = checkpoint.load(checkpoint.checkpoint_dir(run_dir) / f"{which}.pt")
    epoch, recorded = _policy_fields(state, which, run_dir)
    check_compatible(state, config, run_dir)  # as resume does: a hand-edited config.toml is named
    episodes = config.test_episodes if episodes is None else episodes
    if episodes <= 0:
        raise ConfigError(f"--episodes must be positive, got {episodes}")
    seed = config.seed if seed is None else seed

    # The video's place is checked before the env and its renderer start, not after the episodes.
    recording = VideoFile(Path(video), fps) if video else None
    torch.set_num_threads(config.threads)
    env, spec = make_hac_env(config, render_mode="rgb_array" if video else None)
    rng = np.random.default_rng(seed)
    hierarchy = build_hierarchy(config, spec, resolve_device(config.device), rng)
    with checkpoint_fits(run_dir, f"{which}.pt"):
        for level, level_state in zip(hierarchy.levels, state["levels"], strict=True):
            level.load_state_dict(level_state, policy_only=True)
    check_finite_weights(hierarchy, run_dir, f"{which}.pt")

    base = env.unwrapped
    # Rendering is slow (an Ant episode of 729 steps takes minutes in software): show it moving.
    progress = VideoProgress(episodes, hierarchy.max_steps + 1)

    def record() -> None:
        if hasattr(base, "subgoals"):
            base.subgoals = [np.array(g) for g in hierarchy.goals[:-1]]
        recording.append(env.render())
        progress.frame()

    successes = []
    written = None
    try:
        if recording:
            recording.most_frames = episodes * (hierarchy.max_steps + 1)
        for j in range(episodes):
            obs, _ = env.reset(seed=test_seed(seed, epoch) if j == 0 else None)
            if recording:
                hierarchy.goals = [np.asarray(obs["desired_goal"])]  # markers before the first action
                record()
            result = hierarchy.run_episode(env, obs, train=False, on_step=record if recording else None)
            successes.append(result.success)
            if recording:
                progress.episode_done(result.success, result.steps)
        if recording:
            written = recording.close()
    finally:
        try:
            if recording:
                recording.discard()  # a no-op once closed; otherwise no half-written video is left
        finally:
            env.close()
    return EvalResult(float(np.mean(successes)), episodes, epoch, recorded, written)


VIDEO_PROGRESS_EVERY = 10.0
"""Seconds between the progress lines within an episode while recording a video."""


def _say(line: str) -> None:
    """A progress line of ``chac eval --video``: on stderr, so stdout holds only the result."""
    print(line, file=sys.stderr, flush=True)


class VideoProgress:
    """The lines of a recording: every VIDEO_PROGRESS_EVERY seconds within an episode the frames
    so far and the most time left (every episode may run to its last step), and after each
    episode the time left at the pace of the episodes so far."""

    def __init__(self, episodes: int, max_frames: int):
        self.episodes, self.max_frames = episodes, max_frames
        """Episodes to record, and the most frames one can take (its steps and the first frame)."""
        self.started = self.last = time.perf_counter()
        self.done = 0
        """Episodes recorded."""
        self.frames = self.in_episode = 0

    def frame(self) -> None:
        self.frames += 1
        self.in_episode += 1
        now = time.perf_counter()
        if now - self.last < VIDEO_PROGRESS_EVERY:
            return
        self.last = now
        per_frame = (now - self.started) / self.frames
        most_left = (
            self.max_frames - self.in_episode + (self.episodes - self.done - 1) * self.max_frames
        ) * per_frame
        _say(
            f"video: episode {self.done + 1}/{self.episodes}, frame {self.in_episode} of at most "
            f"{self.max_frames}, {per_frame:.2f} s per frame, at most {format_duration(most_left)} left"
        )

    def episode_done(self, success: bool, steps: int) -> None:
        self.done += 1
        elapsed = time.perf_counter() - self.started
        left = elapsed / self.done * (self.episodes - self.done)
        eta = f", about {format_duration(left)} left" if self.done < self.episodes else ""
        _say(
            f"video: episode {self.done}/{self.episodes} {'reached' if success else 'missed'} the goal "
            f"in {steps} steps ({self.in_episode} frames); {self.frames} frames in "
            f"{format_duration(elapsed)}{eta}"
        )
        self.in_episode = 0
        self.last = time.perf_counter()


def _policy_fields(state: dict, which: str, run_dir: Path) -> tuple[int, float]:
    """The epoch of a policy checkpoint and the test success it recorded (NaN if none), or one
    line for a checkpoint that loads but whose fields are not what chac writes."""
    try:
        epoch = state["epoch"]
        epoch_ok = isinstance(epoch, int) and not isinstance(epoch, bool) and epoch >= 0
        if not epoch_ok or not isinstance(state["levels"], list):
            raise TypeError("its epoch or levels are malformed")
        recorded = float("nan")
        if "test_success" in state:
            recorded = float(state["test_success"])
        elif state.get("history"):
            recorded = float(state["history"][-1]["test/success"])
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as e:
        reason = str(e).splitlines()[0][:120] if str(e) else type(e).__name__
        raise checkpoint.CheckpointError(
            f"checkpoint {which}.pt in {run_dir} is not a chac checkpoint ({reason})"
        ) from None
    return epoch, recorded


VIDEO_PROBE = 64 * 1024
"""Bytes written (and removed) to check that a video can be written before the episodes run."""


def _free_bytes(folder: Path) -> int | None:
    """Bytes this process may still write in ``folder`` (root may use the reserved blocks too),
    or None where the file system does not say."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return None
    if st.f_blocks == 0:  # some FUSE file systems report zeros
        return None
    return (st.f_bfree if os.geteuid() == 0 else st.f_bavail) * st.f_frsize


def _frames_in(video: Path) -> int | None:
    """The frames of a finished .mp4, counted by ffmpeg from its index without decoding; None if
    ffmpeg cannot read it (an .mp4 that was cut short has no index)."""
    import imageio_ffmpeg

    command = [imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-v", "error", "-stats", "-i", str(video)]
    done = subprocess.run(
        [*command, "-map", "0:v:0", "-c", "copy", "-f", "null", "-"],
        capture_output=True,
        text=True,
        errors="replace",
    )
    counts = re.findall(r"frame=\s*(\d+)", done.stderr)
    return int(counts[-1]) if done.returncode == 0 and counts else None


GIF_MAX_FPS = 50
"""A GIF's frame delays are whole hundredths of a second, and players stretch a delay under 2."""


def check_video_path(path: Path, fps: int) -> None:
    """A one-line error now if ``path`` cannot be a video file (ffmpeg would otherwise fail after
    the episodes, printing its own lines)."""
    if path.suffix.lower() not in (".mp4", ".gif"):
        raise ConfigError(f"--video must end in .mp4 or .gif, got {path.name}")
    if path.suffix.lower() == ".gif" and fps > GIF_MAX_FPS:
        raise ConfigError(f"a GIF plays at most {GIF_MAX_FPS} fps, got --fps {fps}; record an .mp4 for more")
    if path.is_symlink() and not path.exists():
        raise ConfigError(f"cannot write video {path}: it is a symbolic link to nothing")
    if path.exists() and not path.is_dir() and not path.is_file():  # a FIFO would hang the open
        raise ConfigError(f"cannot write video {path}: it exists and is not a regular file")
    folder = next(parent for parent in path.absolute().parents if parent.exists())
    if not folder.is_dir():
        raise ConfigError(f"cannot write video {path}: {folder} is a file, not a folder")
    existed = path.exists()
    probe = path.with_name(f".{path.stem}.probe-{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "ab"):
            pass
        # Some bytes, flushed: a full disk is refused now, before the episodes and their lines.
        with open(probe, "wb") as f:
            f.write(bytes(VIDEO_PROBE))
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        if not existed:
            with contextlib.suppress(OSError):
                path.unlink()
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            raise RunFault(f"cannot write video {path}: {e.strerror}") from None
        raise ConfigError(f"cannot write video {path}: {e.strerror or e}") from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()
    if not existed:
        path.unlink(missing_ok=True)


def _remove_stale_temporaries(folder: Path, stem: str, suffix: str) -> None:
    """Delete the temporary files of this video that a killed recording left (their process is
    gone); a recording still running keeps its own."""
    prefix = f".{stem}.tmp-"
    for stale in folder.glob(f"{glob.escape(prefix)}*{glob.escape(suffix)}"):
        pid = stale.name[len(prefix) : len(stale.name) - len(suffix)]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            with contextlib.suppress(OSError):
                stale.unlink()
        except (OSError, OverflowError):
            pass  # alive under another user, or not a process id at all


class _Abandon(BaseException):
    """Thrown into imageio-ffmpeg's writer to stop ffmpeg at once rather than wait for it."""


class VideoFile:
    """A video written while its frames come, to a hidden file beside ``path`` that :meth:`close`
    renames into place.

    An .mp4's frames go to ffmpeg (bundled by imageio-ffmpeg) one at a time, so memory stays flat
    however long the recording, and a disk that fills ends the recording when ffmpeg's last block
    leaves it without room for another.
    A .gif's frames are kept and encoded by Pillow at :meth:`close`, so a GIF that could not fit
    in memory is refused at its first frame (``most_frames`` bounds its length).
    """

    def __init__(self, path: Path, fps: int, most_frames: int | None = None):
        check_video_path(path, fps)  # it also makes the folder
        self.path, self.fps = path, fps
        self.most_frames = most_frames
        """The most frames the recording may get; None: not known (a GIF is then not checked)."""
        # Absolute: ffmpeg would read a relative name with a colon (a:b.mp4) as a protocol.
        self.tmp = path.absolute().with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
        _remove_stale_temporaries(self.tmp.parent, path.stem, path.suffix)
        self.frames: list[np.ndarray] = []
        """A GIF's frames so far."""
        self.count = 0
        self._ffmpeg = None
        """imageio-ffmpeg's writer: a generator that frames are sent to."""
        self._closed = False

    @property
    def is_gif(self) -> bool:
        return self.path.suffix.lower() == ".gif"

    def append(self, frame: np.ndarray) -> None:
        try:
            if self.is_gif:
                if not self.frames:
                    self._check_gif_fits(frame)
                self.frames.append(frame)
            else:
                if self._ffmpeg is None:
                    self._ffmpeg = self._start_ffmpeg(frame)
                self._ffmpeg.send(np.ascontiguousarray(frame, dtype=np.uint8))
                # ffmpeg writes in blocks and fails only at the block that does not fit: a disk
                # with less room than the write probe cannot take the next one.
                free = _free_bytes(self.tmp.parent)
                if free is not None and free < VIDEO_PROBE:
                    raise OSError(errno.ENOSPC, "No space left on device")
        except Exception as e:  # OSError from the file, BrokenPipeError from ffmpeg
            raise self._fault(e) from None
        self.count += 1

    def _start_ffmpeg(self, frame: np.ndarray):
        import imageio_ffmpeg

        formats = {3: "rgb24", 4: "rgba"}
        if frame.ndim != 3 or frame.shape[2] not in formats:
            raise ValueError(f"a frame must be height x width x 3 or 4, got shape {frame.shape}")
        try:
            writer = imageio_ffmpeg.write_frames(
                str(self.tmp),
                (frame.shape[1], frame.shape[0]),
                pix_fmt_in=formats[frame.shape[2]],
                fps=self.fps,
                codec="libx264",
                quality=None,  # x264's own default quality, as imageio's writer leaves it
                macro_block_size=1,
                ffmpeg_log_level="quiet",  # a failure is reported in one line, not ffmpeg's
            )
            writer.send(None)  # starts ffmpeg
        except OSError as e:
            raise RuntimeError(f"cannot start ffmpeg ({e.strerror or e})") from None
        return writer

    def _check_gif_fits(self, frame: np.ndarray) -> None:
        if self.most_frames is None:
            return
        # Every frame kept, and up to once more as the encoder's frames.
        need = 2 * frame.nbytes * self.most_frames
        available = available_memory()
        if available is not None and need > available // 2:
            raise ConfigError(
                f"a GIF of up to {self.most_frames:,} frames needs up to {need / 2**30:,.1f} GiB of memory "
                f"and {available / 2**30:,.1f} GiB is available; record an .mp4 (written as it goes) "
                "or fewer --episodes"
            )

    def close(self) -> Path:
        """Finish the encoding and put the video in its place."""
        _say(f"video: {'encoding' if self.is_gif else 'finishing'} {self.count} frames to {self.path}")
        try:
            if not self.count:
                raise ValueError("no frame was recorded")
            if self.is_gif:
                self._write_gif()
            else:
                ffmpeg, self._ffmpeg = self._ffmpeg, None
                ffmpeg.close()  # ffmpeg encodes what it holds and ends
                # Its exit status is not passed on: a file it could not finish is caught here.
                written = _frames_in(self.tmp)
                if written != self.count:
                    raise RuntimeError(f"ffmpeg wrote {written or 0} of its {self.count} frames")
            os.replace(self.tmp, self.path)
        except Exception as e:
            raise self._fault(e) from None
        self._closed = True
        return self.path

    def _write_gif(self) -> None:
        # Pillow directly, to memory first: imageio's GIF writer retries a failed save when it is
        # collected, printing a traceback after the error was reported.
        from PIL import Image

        images = (Image.fromarray(frame) for frame in self.frames[1:])
        encoded = io.BytesIO()
        Image.fromarray(self.frames[0]).save(
            encoded, format="GIF", save_all=True, append_images=images, duration=1000 / self.fps, loop=0
        )
        self.frames.clear()
        with open(self.tmp, "wb") as f:
            f.write(encoded.getbuffer())

    def discard(self) -> None:
        """Stop ffmpeg and remove the unfinished file (nothing once :meth:`close` succeeded)."""
        if self._closed:
            return
        self.frames.clear()
        ffmpeg, self._ffmpeg = self._ffmpeg, None
        try:
            if ffmpeg is not None:
                with contextlib.suppress(_Abandon, Exception):
                    ffmpeg.throw(_Abandon)  # imageio-ffmpeg kills ffmpeg on a BaseException
        finally:
            with contextlib.suppress(OSError):
                self.tmp.unlink()

    def _fault(self, e: Exception) -> Exception:
        """The one-line error for a failure to write, after removing what was written."""
        if isinstance(e, ConfigError):
            return e
        broken_pipe = isinstance(e, BrokenPipeError) or "Broken pipe" in str(e)
        full = getattr(e, "errno", None) in (errno.ENOSPC, errno.EDQUOT) or "No space left" in str(e)
        if broken_pipe or isinstance(e, RuntimeError):
            # ffmpeg died or left its file unfinished: of a full disk if the disk is full now,
            # before the unfinished file is removed.
            free = _free_bytes(self.tmp.parent)
            full = full or (free is not None and free < VIDEO_PROBE)
        self.discard()
        if full:
            reason = "No space left on device"
        elif broken_pipe:
            reason = "ffmpeg stopped before the end"
        else:
            lines = str(e).splitlines()
            reason = (e.strerror if isinstance(e, OSError) else None) or (lines[0][:160] if lines else "")
            reason = reason or type(e).__name__  # a MemoryError has no message
        return RunFault(f"cannot write video {self.path}: {reason}")
