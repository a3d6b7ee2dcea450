"""The Python API, in Stable-Baselines3's shape: ``CHAC(env, eta=..., seed=...).learn(...)``.

    from chac import CHAC
    model = CHAC("chac/PointFourRooms-v0", eta=0.5, seed=0)
    model.learn(total_timesteps=20_000)           # or total_episodes=...
    model.save("point.pt")
    model = CHAC.load("point.pt")
    action, _ = model.predict(obs)               # the primitive action of the whole hierarchy

Options are resolved exactly as ``chac train`` resolves them: the defaults, then the env's preset,
then the keyword options (any field of :class:`chac.config.TrainConfig`, listed in ``help(CHAC)``).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import re
import textwrap
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from chac.algorithm.hierarchy import Episode, EpisodeResult
from chac.config import ConfigError, TrainConfig, coerce, field_docs, resolve
from chac.envs.presets import preset_for
from chac.errors import TrainingInterrupted
from chac.training import checkpoint
from chac.training.run_dir import write_run_config
from chac.training.trainer import Trainer

EnvLike = str | gym.Env | Callable[[], gym.Env]
"""An env id, an env instance (used for training and test episodes) or a function making one."""


def _checked_options(caller: str, options: dict[str, Any]) -> dict[str, Any]:
    """Keyword options checked as the CLI checks its flags: an unknown name or a value of the wrong
    type is a :class:`ConfigError` naming the argument, not an error from deep inside training."""
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(options) - names)
    if unknown:
        raise ConfigError(f"{caller}: unknown option {unknown[0]!r} (see chac train --help)")
    return {name: coerce(name, value, caller, strict=True) for name, value in options.items()}


def _check_env(caller: str, env: Any) -> None:
    if not (isinstance(env, str | gym.Env) or callable(env)):
        raise ConfigError(
            f"{caller}: env must be an env id, a gymnasium.Env or a function making one, got {env!r}"
        )


def _checked_factory(caller: str, make: Callable[[], Any]) -> Callable[[], gym.Env]:
    """``make``, checked each time it is called: what it returns must be a gymnasium.Env."""

    def make_env() -> gym.Env:
        made = make()
        if not isinstance(made, gym.Env):
            raise ConfigError(f"{caller}: the function given as env returned {made!r}, not a gymnasium.Env")
        return made

    return make_env


_FLAG = re.compile(r"--([a-z][a-z0-9-]*)")
_FIELDS = frozenset(f.name for f in dataclasses.fields(TrainConfig))


def _in_python_names(caller: str, error: ConfigError) -> ConfigError:
    """The option checks speak the command line's language (``--batch-size``); from the API the
    same error names the keyword argument (``batch_size``) and who raised it."""
    message = _FLAG.sub(
        lambda m: m[1].replace("-", "_") if m[1].replace("-", "_") in _FIELDS else m[0], str(error)
    )
    return ConfigError(message if message.startswith(f"{caller}:") else f"{caller}: {message}")


def _env_id(env: EnvLike) -> str:
    if isinstance(env, str):
        return env
    instance = env if isinstance(env, gym.Env) else None
    spec = getattr(instance, "spec", None) if instance is not None else None
    if spec is not None and getattr(spec, "id", None):
        return str(spec.id)
    name = type(instance).__name__ if instance is not None else getattr(env, "__name__", "env")
    return "custom/" + (re.sub(r"[^A-Za-z0-9_.-]", "", name) or "env")


def _quiet_of(caller: str, verbose: Any, options: dict[str, Any]) -> dict[str, Any]:
    """``verbose`` (SB3's name) as chac's ``quiet`` and ``verbose`` options, added to ``options``."""
    if verbose is None:
        return options
    if (
        isinstance(verbose, bool | np.bool_)
        or not isinstance(verbose, numbers.Integral)
        or verbose not in (0, 1, 2)
    ):
        raise ConfigError(
            f"{caller}: verbose must be 0 (silent), 1 (a line per epoch) or 2 (and each level's detail), "
            f"got {verbose!r}"
        )
    quiet = verbose == 0
    if "quiet" in options and bool(options["quiet"]) != quiet:
        raise ConfigError(f"{caller}: verbose={verbose} and quiet={options['quiet']!r} disagree; give one")
    return {**options, "quiet": quiet, "verbose": verbose == 2}


def _checked_dir(caller: str, name: str, value: Any) -> Path | None:
    if value is None:
        return None
    if not isinstance(value, str | os.PathLike) or "\0" in os.fspath(value) or not os.fspath(value):
        raise ConfigError(f"{caller}: {name} must be a folder path (str or os.PathLike), got {value!r}")
    return Path(value)


class Callback:
    """Hooks into :meth:`CHAC.learn`, in Stable-Baselines3's spirit: subclass it, override the hooks
    you need, and pass an instance (or a list of them) as ``learn(..., callback=...)``.

    ``self.model`` is the model being trained (set before :meth:`on_training_start`). A hook that
    returns False stops training: :meth:`on_epoch_end` after that epoch (its row and checkpoints
    are written); :meth:`on_episode_end` after that training episode, as Ctrl-C does (latest.pt
    holds the epoch's episodes so far, and the next ``learn`` continues the epoch where it stopped).

    An example, evaluating every ``every`` epochs with Stable-Baselines3's ``evaluate_policy`` in an
    env of its own (so that the training env's random stream is left alone) and keeping the best
    model::

        import gymnasium as gym
        from stable_baselines3.common.evaluation import evaluate_policy

        from chac.api import Callback


        class EvaluateAndSave(Callback):
            def __init__(self, path, every=5, episodes=10):
                self.path, self.every, self.episodes = path, every, episodes
                self.best = float("-inf")

            def on_epoch_end(self, row):
                if row["epoch"] % self.every:
                    return True
                # chac's envs have no time limit of their own: the hierarchy ends each episode.
                env = gym.make(self.model.config.env, max_episode_steps=self.model.hierarchy.max_steps)
                mean_reward, _ = evaluate_policy(self.model, env, self.episodes, warn=False)
                env.close()
                if mean_reward > self.best:
                    self.best = mean_reward
                    self.model.save(self.path)
                return True

    used as ``model.learn(total_timesteps=100_000, callback=EvaluateAndSave("best.pt"))``. (The
    trainer itself runs greedy test episodes every epoch and keeps ``checkpoints/best.pt`` of the
    run directory by test success.)
    """

    model: CHAC

    def on_training_start(self) -> None:
        """At the start of each :meth:`CHAC.learn` call."""

    def on_episode_end(self, result: EpisodeResult) -> bool | None:
        """After each training episode (and its update round); ``result`` says what it did
        (success, steps, ...). ``self.model.num_timesteps`` counts its steps already."""
        return True

    def on_epoch_end(self, row: dict[str, float]) -> bool | None:
        """After each epoch, with its metrics row (a row of progress.csv: test/success, ...)."""
        return True

    def on_training_end(self) -> None:
        """When :meth:`CHAC.learn` returns (also after a hook stopped it)."""


class _EpochFunction(Callback):
    """A plain function of the metrics row as a callback (``learn``'s callable form)."""

    def __init__(self, function: Callable[[dict[str, float]], bool | None]):
        self.function = function

    def on_epoch_end(self, row: dict[str, float]) -> bool | None:
        return self.function(row)


def _callbacks(callback: Any) -> list[Callback]:
    items = callback if isinstance(callback, list | tuple) else [] if callback is None else [callback]
    hooks: list[Callback] = []
    for item in items:
        if isinstance(item, Callback):
            hooks.append(item)
        elif callable(item) and not isinstance(item, type):
            hooks.append(_EpochFunction(item))
        else:
            raise ConfigError(
                "learn: callback must be a function of the metrics row, a chac.api.Callback or a list "
                f"of them, got {item!r}"
            )
    return hooks


class CHAC:
    """Curious Hierarchical Actor-Critic on one goal environment (HAC with ``eta=1``).

    ``CHAC(env, eta=0.5, seed=0, verbose=None, tensorboard_log=None, **options)``: ``env`` is an
    env id, a gymnasium.Env (used for training and test episodes) or a function making one;
    ``verbose`` 0 prints nothing, 1 a line per epoch (chac's ``quiet``; default: lines, as ``chac
    train``), 2 also each level's detail (chac's ``verbose`` option); ``tensorboard_log`` a folder
    for the TensorBoard events, each run in a subfolder named as its run directory (default: the
    run directory itself). The options below are those of ``chac train`` (its ``--help`` says the
    same); the env's preset replaces some defaults, and an option given here wins over both.

    Stable-Baselines3's habits that hold: ``learn(total_timesteps)``, ``predict(obs, state,
    episode_start, deterministic)`` returning ``(action, state)`` (SB3's ``evaluate_policy`` works
    on it), callbacks (functions or :class:`Callback` objects), ``save``/``load``,
    ``num_timesteps``, ``get_env()``, ``verbose``, ``tensorboard_log``.

    What of SB3 is not here:

    - vectorised training: one env, whose episodes the hierarchy runs (``predict`` does take a
      batch of envs' observations);
    - ``policy`` and ``policy_kwargs``, learning-rate schedules, ``set_env``,
      ``get_parameters``/``set_parameters`` and ``custom_objects``: the networks are set by the
      options below (``hidden``, ``actor_lr``, ...), and ``load(path, env=...)`` changes the env;
    - ``learn``'s ``log_interval``, ``tb_log_name``, ``progress_bar`` and ``reset_num_timesteps``:
      a call always continues the run (same run directory), logs once per epoch, and shows a
      progress bar unless ``verbose=0``;
    - a per-step callback hook (``on_step``) and SB3's ready-made callbacks (EvalCallback,
      CheckpointCallback): the hooks are per episode and per epoch, each epoch has greedy test
      episodes, and the run directory keeps ``latest.pt`` and ``best.pt``;
    - a recurrent ``state``: ``predict`` returns None for it, and keeps each env's subgoals itself;
    - ``logger``/``set_logger``: metrics go to progress.csv and TensorBoard.
    """

    default_eta = 0.5

    def __init__(
        self,
        env: EnvLike = TrainConfig.env,
        eta: float | None = None,
        seed: int = 0,
        verbose: int | None = None,
        tensorboard_log: str | os.PathLike[str] | None = None,
        **options: Any,
    ):
        caller = type(self).__name__
        _check_env(caller, env)
        self._tensorboard_log = _checked_dir(caller, "tensorboard_log", tensorboard_log)
        options = _quiet_of(caller, verbose, options)
        values = {"eta": self.default_eta if eta is None else eta, "seed": seed}
        checked = _checked_options(caller, {**values, **options, "env": _env_id(env)})
        values, options = {k: checked.pop(k) for k in ("env", "eta", "seed")}, checked
        # The env's preset applies by its id (an instance of a chac env included), then the options.
        if callable(env) and not isinstance(env, gym.Env):
            env = _checked_factory(caller, env)
        try:
            config, self.origin = resolve({}, {**values, **options})
            self._trainer = Trainer(config, env=None if isinstance(env, str) else env)
        except ConfigError as e:
            raise _in_python_names(caller, e) from None
        self.reset()

    # --- the trainer's state, as SB3 users expect to find it ----------------------------------
    @property
    def config(self) -> TrainConfig:
        return self._trainer.config

    @property
    def hierarchy(self) -> Any:
        return self._trainer.hierarchy

    @property
    def num_episodes(self) -> int:
        """Training episodes so far."""
        return self._trainer.episodes

    @property
    def num_timesteps(self) -> int:
        """Env steps of the training episodes so far (test episodes' steps are not counted)."""
        return self._trainer.env_steps

    @property
    def verbose(self) -> int:
        """0: silent; 1: a line per epoch (and a progress bar); 2: and each level's detail."""
        return 0 if self.config.quiet else 2 if self.config.verbose else 1

    @property
    def history(self) -> list[dict[str, float]]:
        """One metrics row per epoch (the rows of progress.csv)."""
        return self._trainer.history

    @property
    def run_dir(self) -> Path | None:
        return self._trainer.run_dir

    def get_env(self) -> gym.Env:
        """The env training episodes run in (chac's own env, or the adapter around a goal env chac
        did not write). SB3 returns a VecEnv; chac trains on one env and returns it as it is.

        Its episodes have no time limit of their own (the hierarchy ends each one): for a loop of
        your own or SB3's ``evaluate_policy``, wrap it in ``gymnasium.wrappers.TimeLimit(env,
        model.hierarchy.max_steps)``. Stepping it moves the training env on, so a later ``learn``
        is no longer the same as one without those steps; evaluate in an env of your own to keep
        runs reproducible (``gym.make(model.config.env, max_episode_steps=...)``)."""
        return self._trainer.env

    # --- training -----------------------------------------------------------------------------
    def learn(
        self,
        total_timesteps: int | None = None,
        callback: Callable[[dict[str, float]], bool | None] | Callback | Sequence[Any] | None = None,
        *,
        total_episodes: int | None = None,
    ) -> CHAC:
        """Train for ``total_timesteps`` more env steps, or for ``total_episodes`` more training
        episodes (give one), in whole epochs.

        Both round up to whole epochs (an epoch is ``train_episodes`` training episodes, then the
        greedy test episodes, the metrics row and the checkpoints): with ``total_timesteps``,
        training goes on epoch by epoch until the training episodes have taken at least that many
        more env steps, so the epoch in which the count is reached runs to its end (SB3 also
        finishes the rollout in which it reaches ``total_timesteps``). ``num_timesteps`` counts
        them. Only training episodes' steps count, not test episodes'.

        ``callback``: a function of each epoch's metrics row, a :class:`Callback` (hooks at episode
        and epoch ends), or a list of these; returning False stops (see :class:`Callback`).
        Calling ``learn`` again continues where the last call stopped (same run directory); the
        early stop (``early_stop_success``) ends training for good.
        """
        if (total_timesteps is None) == (total_episodes is None):
            raise ConfigError("learn: give total_timesteps or total_episodes (one of them)")
        if total_timesteps is not None:
            name, amount = "total_timesteps", total_timesteps
        else:
            name, amount = "total_episodes", total_episodes
        if isinstance(amount, bool) or not isinstance(amount, numbers.Integral):
            raise ConfigError(f"learn: {name} must be an integer, got {amount!r}")
        if amount <= 0:
            raise ConfigError(f"learn: {name} must be positive, got {amount}")
        amount = int(amount)
        hooks = _callbacks(callback)
        t = self._trainer
        per_epoch = t.config.train_episodes
        # Epochs end at multiples of train_episodes, also after a stop in the middle of one. Each
        # episode takes at least one step, so N more steps need at most N more episodes: a bound
        # for total_timesteps, whose epochs end when the count is reached.
        epochs = math.ceil((t.episodes + amount) / per_epoch)
        target = t.env_steps + amount if name == "total_timesteps" else None
        stopped_in_epoch = False

        def on_episode(result: EpisodeResult) -> bool:
            nonlocal stopped_in_epoch
            answers = [hook.on_episode_end(result) for hook in hooks]
            if any(answer is False for answer in answers):
                stopped_in_epoch = True
                return False
            return True

        def on_epoch(row: dict[str, float]) -> bool:
            answers = [hook.on_epoch_end(row) for hook in hooks]  # every hook hears of every epoch
            if any(answer is False for answer in answers):
                return False
            return target is None or t.env_steps < target

        t.config = dataclasses.replace(t.config, epochs=epochs)
        t.epoch_callback, t.episode_callback = on_epoch, on_episode
        t.tensorboard_log = self._tensorboard_log
        if t.run_dir is not None:
            t._resumed = True  # the run directory exists: continue in it
        for hook in hooks:
            hook.model = self
            hook.on_training_start()
        try:
            t.train()
        except TrainingInterrupted as stop:
            if not stopped_in_epoch:
                raise  # a stop signal: the caller sees it as before
            t._stop_requested = False
            if not t.config.quiet:
                print(f"stopped by the callback: {stop}", flush=True)
        finally:
            t.epoch_callback = t.episode_callback = None
        if target is not None and not stopped_in_epoch and t.config.epochs != t.epoch and t.run_dir:
            # config.toml says the epochs the run reached, not the bound it was started with.
            t.config = dataclasses.replace(t.config, epochs=t.epoch)
            write_run_config(t.run_dir, t.config)
        for hook in hooks:
            hook.on_training_end()
        return self

    def save(self, path: str | Path) -> Path:
        """Everything needed to continue training or to act (written atomically)."""
        path = _checked_path("save", path)
        if not path.name or path.is_dir():  # '/' has no name to write beside and rename
            raise ConfigError(f"save: path must name a file, not a directory: {path}")
        checkpoint.save_atomic(self._trainer.state_dict(), path)
        return path

    @classmethod
    def load(
        cls,
        path: str | Path,
        env: EnvLike | None = None,
        verbose: int | None = None,
        tensorboard_log: str | os.PathLike[str] | None = None,
        **changes: Any,
    ) -> CHAC:
        """A model saved by :meth:`save` (or a run's checkpoint: latest.pt to continue training,
        best.pt to act); ``env`` replaces the saved env id (e.g. an instance).

        ``changes`` may set options that leave the networks' shapes as saved (a device, threads,
        more epochs); one that changes them (``hidden``, ``levels``, ...) is a :class:`ConfigError`."""
        caller = f"{cls.__name__}.load"
        if env is not None:
            _check_env(caller, env)
        tensorboard_dir = _checked_dir(caller, "tensorboard_log", tensorboard_log)
        changes = _checked_options(caller, _quiet_of(caller, verbose, changes))
        state = checkpoint.load(_checked_path(caller, path))
        saved = {k: tuple(v) if isinstance(v, list) else v for k, v in state["config"].items()}
        if cls.default_eta == 1.0 and saved.get("eta", 1.0) != 1.0:
            raise ConfigError(
                f"{caller}: {path} holds a CHAC model (eta {saved['eta']:g}); load it with CHAC.load"
            )
        saved["run_dir"] = ""  # a later learn() writes a run directory of its own
        saved.update(changes)
        if isinstance(env, str):
            saved["env"] = env
        elif callable(env) and not isinstance(env, gym.Env):
            env = _checked_factory(caller, env)
        model = cls.__new__(cls)
        try:
            config = dataclasses.replace(TrainConfig(), **saved)
            config.validate()
            model._trainer = Trainer(config, env=None if env is None or isinstance(env, str) else env)
        except ConfigError as e:
            raise _in_python_names(caller, e) from None
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{caller}: {e}") from None
        model.origin = {}
        model._tensorboard_log = tensorboard_dir
        policy_only = "episodes" not in state  # best.pt: the policy, without what training needs
        try:
            if policy_only:
                for level, level_state in zip(model.hierarchy.levels, state["levels"], strict=True):
                    level.load_state_dict(level_state, policy_only=True)
            else:
                model._trainer.load_state_dict(state)
        except (KeyError, RuntimeError, ValueError, TypeError) as e:
            what = ", ".join(f"{k}={v!r}" for k, v in changes.items()) or "the env given"
            reason = str(e).splitlines()[0][:160] if str(e) else type(e).__name__
            raise ConfigError(
                f"{caller}: {path} does not fit {what} (its networks were saved for other dimensions "
                f"or settings: {reason})"
            ) from None
        model.reset()
        return model

    # --- acting -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the episodes :meth:`predict` is in (every env's subgoals): the next call starts
        afresh. ``episode_start``, or a new desired goal, does so for one env."""
        self._episodes: list[Episode | None] = []
        self._batch: int | None = None
        """The number of envs of the last batched call; None: one env, unbatched."""

    @property
    def subgoals(self) -> list[np.ndarray | None]:
        """The current subgoal of each level below the top during :meth:`predict` (level 0 first),
        of the one env (of the first env of a batch); None before the first call."""
        episode = self._episodes[0] if self._episodes else None
        if episode is None:
            return [None] * (self.config.levels - 1)
        return [np.array(goal) for goal in episode.goals[:-1]]

    def predict(
        self,
        observation: Mapping[str, Any],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """The primitive action the hierarchy takes in ``observation``, as ``(action, state)``.

        ``observation`` is a GoalEnv dict of one env (``observation`` of shape (state_dim,) and
        ``desired_goal``), or a batch of n envs' as a VecEnv gives it (each key of shape (n, dim)):
        then ``action`` has shape (n, action_dim). ``state`` is returned as None and must be None
        (SB3's non-recurrent policies do the same): the model keeps each env's place in the
        hierarchy itself. ``episode_start`` (a bool, or one per env) starts a new episode there;
        so do a new desired goal, a new number of envs, and :meth:`reset`.

        Step by step, each env runs the very loop of the trainer's episodes
        (:class:`chac.algorithm.hierarchy.Episode`): a level keeps the subgoal it was given until
        it, or a higher level's goal, is reached or it has made its H_i attempts; the top level
        proposes until the end goal is reached or prod(H_i) steps are taken, and then a further
        call starts the loop afresh. So with ``deterministic=True`` an env acts, step for step, as
        the trainer's test episodes do on the same env seed.

        ``deterministic`` is True by default, unlike SB3's ``predict`` (False): chac's test
        episodes, by which it reports its success, are greedy, and its exploration (random
        actions, noise at every level) serves training, not acting. ``False`` acts with that
        exploration (nothing is stored), drawing from the model's random generator, so that a later
        ``learn`` is no longer the same as one without this call.
        """
        if not isinstance(deterministic, bool | np.bool_):
            raise ConfigError(f"predict: deterministic must be True or False, got {deterministic!r}")
        if state is not None:
            raise ConfigError(
                f"predict: state must be None (chac keeps each env's subgoals itself), got {state!r}"
            )
        spec = self.hierarchy.spec
        states, n = _observation_part(observation, "observation", spec.state_dim, None)
        desired, _ = _observation_part(observation, "desired_goal", spec.goal_dim, n)
        starts = _episode_starts(episode_start, n)
        if n != self._batch or not self._episodes:
            self._episodes = [None] * (1 if n is None else n)
            self._batch = n
        explore = not deterministic
        if n is None:
            return self._act(0, states, desired, starts[0], explore), None
        actions = [self._act(j, states[j], desired[j], starts[j], explore) for j in range(n)]
        return np.stack(actions), None

    def _act(self, j: int, state: np.ndarray, desired: np.ndarray, start: bool, explore: bool) -> np.ndarray:
        """Env ``j``'s next action: its episode goes on, or a new one starts in this observation."""
        obs = {"observation": state, "desired_goal": desired}
        episode = self._episodes[j]
        if (
            episode is not None
            and episode.action is not None
            and not start
            and np.array_equal(desired, episode.goals[-1])
        ):
            episode.exploring = explore
            action = episode.send(obs)
            if action is not None:
                return self._finite(j, action, state)
        # A new episode: the first call, an episode start, a new goal, or the last episode is over.
        episode = self._episodes[j] = self.hierarchy.episode(obs, train=False, explore=explore)
        assert episode.action is not None
        return self._finite(j, episode.action, state)

    def _finite(self, j: int, action: np.ndarray, state: np.ndarray) -> np.ndarray:
        """``action``, unless an observation within float32's range still overflowed a network (a
        NaN action): then one line, and env ``j`` starts afresh at its next call."""
        if np.isfinite(action).all():
            return action
        self._episodes[j] = None
        raise ConfigError(
            f"predict: the action for observation['observation'] (values up to {np.abs(state).max():g}) "
            "is not finite: the networks overflow float32 on it"
        )


FLOAT32_MAX = float(np.finfo(np.float32).max)


def _checked_path(caller: str, path: Any) -> Path:
    if not isinstance(path, str | os.PathLike):
        raise ConfigError(f"{caller}: path must be a file path (str or os.PathLike), got {path!r}")
    return Path(path)


def _observation_part(observation: Any, key: str, dim: int, n: int | None) -> tuple[np.ndarray, int | None]:
    """``observation[key]`` as a vector of ``dim`` numbers, or a batch of them, with the batch's
    size (None: unbatched); ``n`` is the batch size it must have (None: decide from its shape,
    for the first key). One line saying what is wrong otherwise."""
    if not isinstance(observation, Mapping) or key not in observation:
        raise ConfigError(
            f"predict: the observation must be a GoalEnv dict with {key!r}, got {observation!r}"
        )
    try:
        part = np.asarray(observation[key])
        if np.iscomplexobj(part):  # numpy would drop the imaginary part, with a warning
            raise ConfigError(f"predict: observation[{key!r}] must be real numbers, got {part.tolist()!r}")
        if not np.issubdtype(part.dtype, np.floating):  # the env's own float type is kept
            part = part.astype(np.float64)
    except (TypeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        got = observation[key]
        raise ConfigError(f"predict: observation[{key!r}] must be numbers, got {got!r}") from None
    first = key == "observation"
    if first:
        n = part.shape[0] if part.ndim == 2 else None
        if n == 0:
            raise ConfigError(f"predict: observation[{key!r}] is a batch of no envs (shape {part.shape})")
    expected = (dim,) if n is None else (n, dim)
    if part.shape != expected:
        either = f" or (n_envs, {dim}) for a batch" if first and part.ndim not in (1, 2) else ""
        raise ConfigError(
            f"predict: observation[{key!r}] must have shape {expected}{either}, got {part.shape}"
        )
    if not np.isfinite(part).all():
        raise ConfigError(f"predict: observation[{key!r}] holds NaN or inf: {part.tolist()}")
    if part.size and np.abs(part).max() > FLOAT32_MAX:
        # The networks compute in float32, where such a value is inf and the action NaN. Finite
        # values beyond the observation space are used as given, as SB3's predict does.
        raise ConfigError(
            f"predict: observation[{key!r}] holds {np.abs(part).max():g}, beyond float32's range "
            f"(+-{FLOAT32_MAX:.3g}) in which the networks compute"
        )
    return part, n


def _episode_starts(episode_start: Any, n: int | None) -> list[bool]:
    """``episode_start`` as one bool per env (one for an unbatched observation)."""
    count = 1 if n is None else n
    if episode_start is None:
        return [False] * count
    starts = np.asarray(episode_start)
    if starts.dtype != np.bool_ and not (
        np.issubdtype(starts.dtype, np.integer) and np.isin(starts, (0, 1)).all()
    ):
        raise ConfigError(f"predict: episode_start must be booleans, got {episode_start!r}")
    if starts.size != count or starts.ndim > 1:
        raise ConfigError(
            f"predict: episode_start must be {'one bool' if n is None else f'{n} bools (one per env)'}, "
            f"got {episode_start!r}"
        )
    return [bool(s) for s in starts.reshape(-1)]


class HAC(CHAC):
    """Plain HAC: CHAC with eta = 1 (no forward model, no curiosity); ``HAC(env, seed=0, verbose=None,
    tensorboard_log=None, **options)``, everything else as :class:`CHAC`."""

    default_eta = 1.0

    def __init__(self, env: EnvLike = TrainConfig.env, seed: int = 0, **options: Any):
        if "eta" in options and options["eta"] != 1.0:
            raise ConfigError("HAC is CHAC with eta = 1; use CHAC for another eta")
        options.pop("eta", None)
        super().__init__(env, eta=1.0, seed=seed, **options)


def _plain_value(value: Any) -> str:
    if isinstance(value, tuple):
        return "(" + ", ".join(map(repr, value)) + ("," if len(value) == 1 else "") + ")"
    return repr(value)


def options_doc(skip: tuple[str, ...] = ()) -> str:
    """Every option with its default and its doc on one line, from :class:`TrainConfig`'s field docs
    (the same text as ``chac train --help``), and the default env's preset where it differs."""
    from chac.algorithm.curiosity import NORMALISERS

    docs = field_docs()
    preset = preset_for(TrainConfig.env)
    lines = ["Options (keyword arguments; default, then what the default env's preset sets):", ""]
    for f in dataclasses.fields(TrainConfig):
        if f.name in skip:
            continue
        doc = " ".join(docs.get(f.name, "").split())
        if f.name == "curiosity_norm":
            doc += ": " + ", ".join(NORMALISERS)
        default = _plain_value(f.default)
        if f.name in preset and preset[f.name] != f.default:
            default += f" ({TrainConfig.env}: {_plain_value(preset[f.name])})"
        lines.append(f"- {f.name} = {default}: {doc}")
    return "\n".join(lines)


def _with_options(doc: str | None, skip: tuple[str, ...] = ()) -> str:
    """A class docstring with the options appended (``help(CHAC)`` lists them all)."""
    return (doc or "").rstrip() + "\n\n" + textwrap.indent(options_doc(skip), "    ") + "\n"


# verbose: the option is the argument's 2 (SB3's verbose=2), so it is not a keyword of its own.
CHAC.__doc__ = _with_options(CHAC.__doc__, skip=("verbose",))
HAC.__doc__ = _with_options(HAC.__doc__, skip=("eta", "verbose"))
