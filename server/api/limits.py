"""Work and memory bounds per request, so no request can make the machine work for days
or allocate more than it has. Violations raise `SpecError` naming the field to change."""

from __future__ import annotations

import dataclasses

from core.evaluation.evaluate import EvalConfig
from core.learning.config import TrainConfig
from core.spec.specs import ScenarioSpec, SpecError

MAX_ENV_STEPS_PER_RUN = 5_000_000  # episodes x horizon
MAX_JOB_EPISODES = 2_000_000  # summed over the runs of a job
MAX_REPLAY_BYTES = 1 << 30  # replay memory of one run
MAX_EVAL_CELLS = 250_000_000  # trials x teams x agents x houses x demands x levels in one evaluation call
GiB = float(1 << 30)


def check_config(cfg: TrainConfig, prefix: str = "") -> None:
    p = f"{prefix}." if prefix else ""
    steps = cfg.episodes * cfg.scenario.horizon
    if steps > MAX_ENV_STEPS_PER_RUN:
        raise SpecError(f"{p}episodes", f"episodes x horizon must be at most {MAX_ENV_STEPS_PER_RUN}, got "
                                        f"{cfg.episodes} x {cfg.scenario.horizon}")
    obs = cfg.scenario.houses * cfg.scenario.demands * cfg.scenario.levels
    replay = cfg.team.n * cfg.learner.buffer_size * (2 * obs * 4 + 8 + 4)
    if replay > MAX_REPLAY_BYTES:
        raise SpecError(f"{p}config.learner.buffer_size",
                        f"replay memory would need {replay / GiB:.1f} GiB (agents x buffer_size x belief size); "
                        f"at most 1 GiB, lower buffer_size")


def check_episodes(total: int, field: str = "configs") -> None:
    if total > MAX_JOB_EPISODES:
        raise SpecError(field, f"the job's runs total {total} episodes; at most {MAX_JOB_EPISODES}")


def check_eval(ec: EvalConfig, scenario: ScenarioSpec, n_agents: int, teams: int = 1, field: str = "trials") -> None:
    cells = ec.trials * teams * n_agents * scenario.houses * scenario.demands * scenario.levels
    if cells > MAX_EVAL_CELLS:
        most = MAX_EVAL_CELLS // max(1, teams * n_agents * scenario.houses * scenario.demands * scenario.levels)
        raise SpecError(field, f"must be at most {most} for {teams} team(s) of {n_agents} agents on "
                               f"{scenario.houses} houses, got {ec.trials}")


# ---------------------------------------------------------------------------- work inside one request
# A request answers within about a second, so the server stays quick while it computes (issue 23). The exact
# solve costs about 1e8 units of core.potential.exact.Problem.work a second of one core (docs/performance.md:
# 3 houses x 3 agents, 2.9e7, 0.2-0.5 s; 4 x 3, 1.9e9, 9-25 s): a request solves at most REQUEST_WORK, which
# takes every team of up to 4 agents on 3 houses (and smaller). Beyond it, or beyond the solver's budget (the
# heuristic then stands in, and simulating it costs ms a trial), the same body runs as a `potential` job.
REQUEST_WORK = 100_000_000
REQUEST_TRIALS = 1000  # trials a request simulates (the optimum, the planner's beliefs, random): see schemas


def check_request_potential(cfg: TrainConfig, ec: EvalConfig, where: str = "config") -> None:
    """Raise ApiError 422 with `as_job` when the potential of `cfg` under `ec` is more than a request computes:
    naming `<where>.team.agents` when the scenario with one agent would fit (the team makes it big), else
    `<where>.scenario.houses`."""
    from core.evaluation.evaluate import eval_params
    from core.potential.exact import Problem

    from .errors import ApiError

    def work(team) -> float | None:
        """The exact solve's work, or None beyond the solver's budget (the heuristic stands in)."""
        pb = Problem(eval_params(cfg.scenario, [team], dataclasses.replace(ec, trials=1)))
        return pb.work if pb.fits() else None

    w = work(cfg.team)
    if w is not None and w <= REQUEST_WORK:
        return
    one = work(dataclasses.replace(cfg.team, agents=cfg.team.agents[:1]))
    field = f"{where}.team.agents" if one is not None and one <= REQUEST_WORK else f"{where}.scenario.houses"
    size = f"{cfg.team.n} agent{'s' if cfg.team.n > 1 else ''} on {cfg.scenario.houses} houses"
    why = (f"the exact potential of {size} is {w:.2g} units of solver work, more than a request computes "
           f"(at most {REQUEST_WORK:.0e}, about a second)" if w is not None else
           f"{size} is beyond the exact solver's budget: its heuristic is simulated trial by trial, which a "
           "request does not do")
    raise ApiError(422, f"{field}: {why}; run it as a job: POST /api/jobs with the same body and "
                        '"kind": "potential"', field, as_job="potential")


def check_request_replay(cfg: TrainConfig, ec: EvalConfig, policy: str) -> None:
    """A replay of the optimum or the planner solves the team's exact potential (the planner: and its tables)
    in the request unless this process holds them: at most REQUEST_WORK of solver work, else a 422 naming
    `policy` (the trial's score is in the run's evaluation, which a job computed). Beyond the solver's budget
    the heuristic's one trial is simulated step by step, a fraction of a second."""
    from core.evaluation.evaluate import OPTIMUM, PLANNER, eval_params
    from core.potential import exact, planner
    from core.potential.exact import Problem

    from .errors import ApiError

    if policy not in (OPTIMUM, PLANNER):
        return
    params = eval_params(cfg.scenario, [cfg.team], dataclasses.replace(ec, trials=1))
    pb = Problem(exact.first_row(params))
    have = exact.is_cached(params) if policy == OPTIMUM else planner.is_cached(params)
    if not pb.fits() or pb.work <= REQUEST_WORK or have:
        return
    size = f"{cfg.team.n} agent{'s' if cfg.team.n > 1 else ''} on {cfg.scenario.houses} houses"
    raise ApiError(422, f"policy: replaying the {policy} of {size} solves its exact potential, {pb.work:.2g} units "
                        f"of solver work, more than a request computes (at most {REQUEST_WORK:.0e}, about a second); "
                        "this trial's score under it is in the run's evaluation (GET /api/runs/{id}/evaluation"
                        "?trial=N)", "policy")


# ---------------------------------------------------------------------------- the job queue
def check_queue(storage, settings) -> None:
    """A bounded queue: 429 with Retry-After while `settings.max_queued` jobs wait."""
    from .errors import ApiError

    queued = storage.job_counts().get("queued", 0)
    if queued >= settings.max_queued:
        raise ApiError(429, f"the job queue is full ({queued} jobs queued, at most {settings.max_queued}); "
                            f"retry in {settings.queue_retry_after} s or cancel queued jobs", None,
                       headers={"Retry-After": str(settings.queue_retry_after)})


# ---------------------------------------------------------------------------- request bodies
class BodyLimitMiddleware:
    """Refuse request bodies over `max_bytes` with 413 JSON, counting the bytes as they stream in.

    A declared Content-Length over the limit is refused before reading anything; otherwise the
    body is read here (at most `max_bytes` of it is ever held) and replayed to the app, so a
    chunked body or one whose Content-Length lies is cut off at the limit too.
    """

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, int(max_bytes)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        declared = _content_length(scope)
        if declared is not None and declared > self.max_bytes:
            return await self._too_large(scope, receive, send, declared)
        chunks, size = [], 0
        while True:
            msg = await receive()
            if msg["type"] != "http.request":  # the client went away: let the app see it
                chunks = None
                first = msg
                break
            body = msg.get("body", b"")
            size += len(body)
            if size > self.max_bytes:
                return await self._too_large(scope, receive, send, None)
            chunks.append(body)
            if not msg.get("more_body", False):
                break
        if chunks is None:
            replay = [first]
        else:
            replay = [{"type": "http.request", "body": b"".join(chunks), "more_body": False}]

        async def replayed():
            return replay.pop(0) if replay else await receive()

        return await self.app(scope, replayed, send)

    async def _too_large(self, scope, receive, send, declared: int | None):
        from starlette.responses import JSONResponse

        got = f"Content-Length {declared}" if declared is not None else f"more than {self.max_bytes} bytes"
        resp = JSONResponse({"detail": f"request body too large: at most {self.max_bytes} bytes, got {got}",
                             "field": None}, status_code=413, headers={"Connection": "close"})
        await resp(scope, receive, send)


def _content_length(scope) -> int | None:
    for k, v in scope.get("headers", ()):
        if k == b"content-length":
            try:
                return int(v)
            except ValueError:
                return None
    return None
