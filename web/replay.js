// The replay transport: play/pause, speed, a scrubbable timeline and frame steps for the
// replay in the 3-D scene (the server renders it; this drives it over /api/replay). The
// badge over the scene says LIVE or REPLAY, so a replay is never mistaken for the robot.
import { api } from "./api.js";

const $ = (id) => document.getElementById(id);
const POLL_MS = 100;

export class ReplayControl {
  constructor(ui) {
    this.ui = ui;
    this.state = { active: false };
    this.timeListeners = [];
    this.closeListeners = [];
    this.inFlight = false;
    this.pendingT = null;
    this.scrubbing = false;
    $("rp-play").addEventListener("click", () => this.togglePlay());
    $("rp-back").addEventListener("click", () => this.step(-1));
    $("rp-fwd").addEventListener("click", () => this.step(1));
    $("rp-close").addEventListener("click", () => this.close());
    $("rp-speed").addEventListener("change", () => this.change({ speed: Number($("rp-speed").value) }));
    const slider = $("rp-time");
    slider.addEventListener("input", () => {
      this.scrubbing = true;
      this.scrub(Number(slider.value));
    });
    slider.addEventListener("change", () => (this.scrubbing = false));
    document.addEventListener("keydown", (event) => this.onKey(event));
    ui.on("status", (trial) => {
      if (ui.running && this.state.active) this.ended("A trial started: the scene shows the live robot again.");
    });
    // The Run tab always shows the live robot.
    ui.onTab((tab) => {
      if (tab === "run" && this.active) this.close();
    });
    setInterval(() => this.poll(), POLL_MS);
  }

  get active() {
    return !!this.state.active;
  }

  /** Replay one recording, or two on one timeline (the second as a ghost). */
  async open(names) {
    if (this.ui.running) {
      this.ui.notify("A trial is running: replay is available when it has ended (the scene shows the live robot).");
      return false;
    }
    try {
      this.show(await api("POST", "/api/replay", { recordings: names }));
      return true;
    } catch (err) {
      this.ui.fail(err);
      return false;
    }
  }

  async close() {
    try {
      await api("DELETE", "/api/replay");
    } catch (err) {
      this.ui.fail(err);
    }
    this.ended(null);
  }

  ended(message) {
    this.state = { active: false };
    $("transport").hidden = true;
    const mode = $("scene-mode");
    mode.textContent = "LIVE";
    mode.classList.remove("replay");
    for (const fn of this.closeListeners) fn();
    if (message) this.ui.notify(message, "info");
  }

  show(state) {
    this.state = state;
    if (!state.active) return this.ended(null);
    $("transport").hidden = false;
    const mode = $("scene-mode");
    mode.textContent = state.tracks.length > 1 ? "REPLAY · 2 TRIALS (2nd = ghost)" : "REPLAY";
    mode.classList.add("replay");
    const slider = $("rp-time");
    slider.max = state.duration_s;
    slider.step = state.frame_s;
    if (!this.scrubbing) slider.value = state.t;
    $("rp-play").textContent = state.playing ? "❚❚" : "▶";
    $("rp-play").setAttribute("aria-label", state.playing ? "pause" : "play");
    $("rp-speed").value = String(state.speed);
    $("rp-clock").textContent = `${state.t.toFixed(2)} / ${state.duration_s.toFixed(2)} s`;
    $("rp-title").textContent = state.tracks.map((t) => `${t.controller.toUpperCase()} ${t.name}`).join(" vs ");
    $("rp-title").title = $("rp-title").textContent;
    for (const fn of this.timeListeners) fn(state.t, state);
  }

  async change(fields) {
    if (!this.active) return;
    try {
      this.show(await api("PATCH", "/api/replay", fields));
    } catch (err) {
      if (err.status === 409) this.ended(null);
      this.ui.fail(err);
    }
  }

  /** Scrub to t: one request in flight at a time, the newest position wins. */
  async scrub(t) {
    this.pendingT = t;
    $("rp-clock").textContent = `${t.toFixed(2)} / ${this.state.duration_s.toFixed(2)} s`;
    if (this.inFlight) return;
    this.inFlight = true;
    while (this.pendingT !== null) {
      const next = this.pendingT;
      this.pendingT = null;
      await this.change({ t: next, playing: false });
    }
    this.inFlight = false;
  }

  togglePlay() {
    this.change({ playing: !this.state.playing });
  }

  step(frames) {
    const s = this.state;
    const t = Math.min(Math.max(s.t + frames * s.frame_s, 0), s.duration_s);
    this.change({ t, playing: false });
  }

  onKey(event) {
    if (!this.active || event.target.closest("input, select, textarea")) return;
    if (event.key === " ") {
      event.preventDefault();
      this.togglePlay();
    } else if (event.key === "ArrowLeft") {
      event.preventDefault();
      this.step(-1);
    } else if (event.key === "ArrowRight") {
      event.preventDefault();
      this.step(1);
    }
  }

  async poll() {
    if (!this.active || !this.state.playing || this.inFlight) return;
    try {
      this.show(await api("GET", "/api/replay"));
    } catch {
      /* a transient failure: the next poll tries again */
    }
  }
}
