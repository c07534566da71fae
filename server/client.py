"""``Lab``: a small synchronous client of the `vgc serve` REST API, for scripted experiments.

A script says what to run and reads the results as plain dicts (the JSON the API
answers), so what a script sees is what /openapi.json documents::

    with Lab() as lab:
        pid = lab.wait(lab.start_trial(controller="pid", duration_s=10)["id"])
        vg = lab.wait(lab.start_trial(controller="vg", duration_s=10)["id"])
        print(lab.compare(pid["recording"], vg["recording"])["mean_S_reduction_percent"])

Every failure is a ``LabError`` carrying the server's stable error code, so a script
can branch on ``err.code == "trial_running"`` instead of parsing sentences.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import httpx

__all__ = ["Lab", "LabError", "DONE"]

DONE = ("completed", "stopped", "aborted")
"""Trial statuses after which nothing moves any more."""


class LabError(Exception):
    """The server refused a request, or could not be reached.

    ``status`` is the HTTP status (0 when no answer came at all: connection refused,
    timeout), ``code`` the stable error code of the body ``{"error", "message"}``
    (``trial_running``, ``invalid_parameter``, ``unreachable``, ...) and ``message``
    the server's sentence saying what was wrong.
    """

    def __init__(self, status: int, code: str, message: str) -> None:
        self.status = status
        self.code = code
        self.message = message
        super().__init__(f"{message} (HTTP {status}, {code})" if status else message)


class Lab:
    """A connection to one `vgc serve` (one httpx client, reused across requests).

    ``token`` is only needed when the server was started with ``--token``; it is sent
    as ``Authorization: Bearer`` on every request (read-only views simply ignore it).
    """

    def __init__(
        self, url: str = "http://127.0.0.1:8000", token: str | None = None, timeout: float = 30.0
    ) -> None:
        self.url = url.rstrip("/")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout)

    # -- plumbing ------------------------------------------------------------------
    def _request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        try:
            r = self._http.request(method, path, **kwargs)
        except httpx.TransportError as err:
            # One exception type for scripts: an unreachable server is a LabError too.
            msg = f"cannot reach the lab server at {self.url}: {err}"
            raise LabError(0, "unreachable", msg) from err
        if r.status_code >= 400:
            try:
                body = r.json()
                code, message = str(body["error"]), str(body["message"])
            except (ValueError, KeyError, TypeError):
                code, message = "http_error", r.text.strip() or r.reason_phrase
            raise LabError(r.status_code, code, message)
        return r

    def _json(self, method: str, path: str, **kwargs: Any) -> Any:
        return self._request(method, path, **kwargs).json()

    # -- the robot -----------------------------------------------------------------
    def health(self) -> dict[str, Any]:
        """``{"status": "ok", "version", "backend"}``: cheap, so use it to check the URL."""
        return self._json("GET", "/api/health")

    def robot(self) -> dict[str, Any]:
        """Geometry, backend, current configuration and the running trial's id (if any)."""
        return self._json("GET", "/api/robot")

    def estop(self) -> dict[str, Any]:
        """Zero the outputs and abort the trial (planning or running): ``outputs_zeroed``,
        ``message``, ``trial`` (the aborted one, or None) and the robot process's
        timestamps. Needs no token, so a script's ``finally`` can always call it."""
        return self._json("POST", "/api/estop")

    # -- trials --------------------------------------------------------------------
    def start_trial(
        self,
        path: str = "circle",
        controller: str = "vg",
        duration_s: float | None = None,
        gains: dict[str, float] | None = None,
        rate_hz: float = 1000.0,
        **path_options: Any,
    ) -> dict[str, Any]:
        """Start a trial and return it at once (status "running"); see ``wait``.

        ``path_options`` are the path's own fields (``radius_m=0.05``, ``start=[...]``,
        ``points_m=[...]``); anything left out is the paper's, as with `vgc run`.
        Raises LabError 409 ``trial_running`` while another trial runs.
        """
        body: dict[str, Any] = {"path": {"kind": path, **path_options},
                                "controller": controller, "rate_hz": rate_hz}  # fmt: skip
        if duration_s is not None:
            body["duration_s"] = duration_s
        if gains:
            body["gains"] = dict(gains)
        return self._json("POST", "/api/trials", json=body)

    def trial(self, trial_id: str) -> dict[str, Any]:
        """The trial now: status, progress, spec and (once done) its result."""
        return self._json("GET", f"/api/trials/{trial_id}")

    def trials(self) -> list[dict[str, Any]]:
        """Every trial this server has run, oldest first."""
        return self._json("GET", "/api/trials")

    def wait(self, trial_id: str, timeout: float = 120.0, poll_s: float = 0.1) -> dict[str, Any]:
        """Poll until the trial is completed, stopped or aborted, and return it. Given an
        experiment's id (``e...``), ``wait_experiment`` instead.

        Trials run on the wall clock, so ``timeout`` must exceed the trial's duration;
        on timeout the trial keeps running (TimeoutError: the script decides to stop it).
        """
        if trial_id.startswith("e"):
            return self.wait_experiment(trial_id, timeout=timeout)
        deadline = time.monotonic() + timeout
        while True:
            t = self.trial(trial_id)
            if t["status"] in DONE:
                return t
            if time.monotonic() > deadline:
                raise TimeoutError(f"trial {trial_id} still {t['status']} after {timeout:g} s")
            time.sleep(poll_s)

    def stop(self, trial_id: str) -> dict[str, Any]:
        """End the trial at the next 10 ms block (status "stopped"); the recording is kept."""
        return self._json("POST", f"/api/trials/{trial_id}/stop")

    # -- experiments -----------------------------------------------------------------
    def experiment(self, name: str | dict[str, Any], *, grid: dict[str, Any] | None = None,
                   conditions: list[dict[str, Any]] | None = None, repeats: int = 3,
                   order: str = "randomized", seed: int = 0,
                   noise: str | dict[str, float] | None = None) -> dict[str, Any]:  # fmt: skip
        """Queue an experiment and return it (status "queued"); see ``wait``.

        ``grid`` is ``{"paths": [...], "controllers": [...], "gain_presets": [...],
        "duration_s": ...}``, or ``conditions`` a list of ``{"label", "trial": <a
        POST /api/trials body>}``. A whole experiment document may be given instead of
        ``name``. Trials started by hand meanwhile get LabError 409 ``experiment_running``.
        """
        if isinstance(name, dict):
            body = dict(name)
        else:
            body = {"name": name, "repeats": repeats, "order": order, "seed": seed}
            if grid is not None:
                body["grid"] = grid
            if conditions is not None:
                body["conditions"] = conditions
            if noise is not None:
                body["noise"] = noise
        return self._json("POST", "/api/experiments", json=body)

    def experiment_status(self, experiment_id: str) -> dict[str, Any]:
        """The experiment now: status, progress, its trials and its ``summary``."""
        return self._json("GET", f"/api/experiments/{experiment_id}")

    def wait_experiment(self, experiment_id: str, timeout: float = 3600.0, poll_s: float = 0.5,
                        progress=None) -> dict[str, Any]:  # fmt: skip
        """Poll until the experiment is completed or cancelled, or paused or interrupted
        (which need a person: the emergency stop pauses it), and return it."""
        deadline = time.monotonic() + timeout
        while True:
            e = self.experiment_status(experiment_id)
            if progress is not None:
                progress(e)
            if e["status"] in ("completed", "cancelled", "paused", "interrupted"):
                return e
            if time.monotonic() > deadline:
                raise TimeoutError(f"experiment {experiment_id} still {e['status']} after "
                                   f"{timeout:g} s")  # fmt: skip
            time.sleep(poll_s)

    def pause_experiment(self, experiment_id: str) -> dict[str, Any]:
        """Hold it after the current trial."""
        return self._json("POST", f"/api/experiments/{experiment_id}/pause")

    def resume_experiment(self, experiment_id: str) -> dict[str, Any]:
        """Run the rest of a paused or interrupted experiment."""
        return self._json("POST", f"/api/experiments/{experiment_id}/resume")

    def cancel_experiment(self, experiment_id: str) -> dict[str, Any]:
        """Stop its current trial and skip the rest."""
        return self._json("POST", f"/api/experiments/{experiment_id}/cancel")

    def experiment_results(self, experiment_id: str, fmt: str = "csv") -> bytes:
        """Its one-row-per-trial table: ``fmt`` "csv" or "parquet"."""
        return self._request("GET", f"/api/experiments/{experiment_id}/results.{fmt}").content

    # -- recordings and analysis -----------------------------------------------------
    def recordings(self) -> list[dict[str, Any]]:
        """Every recording's summary, newest first (``name`` is what ``compare`` takes)."""
        return self._json("GET", "/api/recordings")

    def compare(self, a: str, b: str) -> dict[str, Any]:
        """B against A by recording name, with ``mean_S_reduction_percent``: B's mean S
        reduction relative to A (what `vgc compare A B --json` prints)."""
        return self._json("GET", "/api/compare", params={"a": a, "b": b})

    def compare_png(self, a: str, b: str) -> bytes:
        """The comparison figure (the paper's Fig. 8/9/11 layout) as PNG bytes."""
        return self._request("GET", "/api/compare.png", params={"a": a, "b": b}).content

    def sensitivity(self, config: Sequence[float], direction: str = "x") -> dict[str, Any]:
        """Lambda (Eq. 8) at ``config`` (alpha1, beta1, alpha2, beta2 in rad) for a moving
        direction: ``x``, ``-y``, ... or ``"dx,dy,dz"``."""
        params = {"config": [float(c) for c in config], "direction": direction}
        return self._json("GET", "/api/sensitivity", params=params)

    # -- lifetime ------------------------------------------------------------------
    def close(self) -> None:
        """Close the connection pool (the server is not touched)."""
        self._http.close()

    def __enter__(self) -> Lab:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
