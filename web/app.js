// The dashboard's entry point: tabs, the always-visible emergency stop, notices, and the
// one telemetry WebSocket whose status messages keep every view in step with the robot.
import { api, ApiError, setToken } from "./api.js";
import { RunView } from "./run.js";
import { RecordingsView } from "./recordings.js";
import { ReplayControl } from "./replay.js";
import { CompareView } from "./compare.js";
import { ExperimentsView } from "./experiments.js";

const $ = (id) => document.getElementById(id);

/** Shared by the views: what the server is doing, and how to tell the user. */
export const ui = {
  defaults: null,
  trial: null, // the latest trial status from the server (TrialPublic), or null
  listeners: { status: [], sample: [], token: [] },
  tab: "run",

  get running() {
    return !!this.trial && ["planning", "running", "stopping"].includes(this.trial.status);
  },

  /** Show a sentence to the user (kind: "error" or "info"); errors stay until dismissed. */
  notify(message, kind = "error") {
    const box = $("notice");
    $("notice-text").textContent = message;
    box.classList.toggle("info", kind === "info");
    box.hidden = false;
    clearTimeout(this._noticeTimer);
    if (kind === "info") this._noticeTimer = setTimeout(() => (box.hidden = true), 5000);
  },

  /** Report an error from an API call (ApiError messages are already sentences). A 401
   *  means the server was started with --token: ask for it once, keep it in this browser. */
  fail(err) {
    if (err instanceof ApiError && err.status === 401) {
      const given = window.prompt(`${err.message}\nThis server needs its token for everything but viewing. Token:`);
      if (given) {
        setToken(given.trim());
        this.notify("Token saved in this browser: try again.", "info");
        for (const fn of this.listeners.token) fn();
        return;
      }
    }
    this.notify(err instanceof ApiError ? err.message : `Unexpected problem: ${err.message || err}`);
  },

  on(kind, fn) {
    this.listeners[kind].push(fn);
  },
};

const ESTOP_TRY_MS = 1000;
const ESTOP_TRIES = 5;

// The stop is idempotent and answered within ~0.5 s (the server's confirmation wait),
// so a press with no answer by ESTOP_TRY_MS (a lost connection, seen twice in ~3,000
// stops under load: docs/performance.md) is pressed again on a fresh request.
async function emergencyStop() {
  for (let attempt = 1; ; attempt++) {
    try {
      const stop = await api("POST", "/api/estop", undefined, { timeoutMs: ESTOP_TRY_MS });
      const retried = attempt > 1 ? ` (answered on try ${attempt})` : "";
      ui.notify(`Emergency stop: ${stop.message}${retried}.`, stop.outputs_zeroed ? "info" : "error");
      return;
    } catch (err) {
      if (!(err instanceof ApiError && err.code === "timeout") || attempt >= ESTOP_TRIES) {
        ui.fail(err);
        return;
      }
    }
  }
}

function selectTab(name) {
  ui.tab = name;
  for (const btn of document.querySelectorAll(".tabs button")) {
    btn.setAttribute("aria-selected", String(btn.dataset.tab === name));
  }
  for (const panel of ["run", "recordings", "compare", "experiments"]) {
    $(`panel-${panel}`).hidden = panel !== name;
  }
  document.querySelector(".layout").classList.toggle("wide-side", name !== "run");
  for (const fn of tabListeners) fn(name);
}
const tabListeners = [];
ui.selectTab = selectTab;
ui.onTab = (fn) => tabListeners.push(fn);

function showRobotState() {
  const el = $("robot-state");
  const t = ui.trial;
  if (ui.running) {
    el.textContent = `● trial ${t.id} ${t.status} — ${t.spec.controller.toUpperCase()} on the ${t.spec.path}`;
    el.className = "robot-state running";
  } else {
    el.textContent = t ? `idle — last trial ${t.id} ${t.status}` : "idle";
    el.className = "robot-state";
  }
}

function connectTelemetry() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${scheme}://${location.host}/api/telemetry?rate=30`);
  ws.onmessage = (event) => {
    const msg = JSON.parse(event.data);
    if (msg.type === "status") {
      if (msg.trial) ui.trial = msg.trial;
      showRobotState();
      for (const fn of ui.listeners.status) fn(msg.trial);
    } else if (msg.type === "sample") {
      for (const fn of ui.listeners.sample) fn(msg);
    }
  };
  ws.onclose = () => {
    $("robot-state").textContent = "reconnecting…";
    setTimeout(connectTelemetry, 1000);
  };
}

async function main() {
  $("estop").addEventListener("click", emergencyStop);
  document.addEventListener("keydown", (event) => {
    if (event.key === "Escape") {
      event.preventDefault();
      emergencyStop();
    }
  });
  $("notice-close").addEventListener("click", () => ($("notice").hidden = true));
  for (const btn of document.querySelectorAll(".tabs button")) {
    btn.addEventListener("click", () => selectTab(btn.dataset.tab));
  }
  try {
    const [defaults, health, trials] = await Promise.all([
      api("GET", "/api/defaults"), api("GET", "/api/health"), api("GET", "/api/trials"),
    ]);
    ui.defaults = defaults;
    $("backend-label").textContent = `${health.version} · ${health.backend === "sim" ? "simulation" : health.backend} backend`;
    ui.trial = trials.length ? trials[trials.length - 1] : null;
  } catch (err) {
    ui.fail(err);
    return;
  }
  const replay = new ReplayControl(ui);
  ui.replay = replay;
  ui.runView = new RunView(ui);
  ui.recordingsView = new RecordingsView(ui, replay);
  ui.compareView = new CompareView(ui, replay);
  ui.experimentsView = new ExperimentsView(ui);
  showRobotState();
  connectTelemetry();
  selectTab("run");
  window.vgc = ui; // for the browser tests and for poking around in the console
  document.body.dataset.ready = "true";
}

main();
