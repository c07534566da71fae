// The Run view: the trial form (with a plan preview that flags unreachable paths before
// anything moves), Start / Stop, the trial's state and result, live plots, and the
// "compare" button that runs the same path with the other controller.
import { api, ApiError } from "./api.js";
import { COLORS, PlotGroup, mainPlane, project } from "./plots.js";
import { PathPlot } from "./plot.js";

const $ = (id) => document.getElementById(id);
const GAINS = {
  pid: [["kp", "kp (V/m)"], ["ki", "ki (V/(m·s))"], ["kd", "kd (V·s/m)"]],
  vg: [["k1", "k1 (V/m)"], ["ki", "ki (V/(m·s))"], ["k2", "k2 (V·s/m)"]],
};
// What each way of setting VG's k1, k2 means, in one line (the server's TrialSpec decides).
const VG_RULES = {
  paper: "VG with the paper's Table 2 k1, k2 for this path. On this model they make VG several times stiffer than the paper's PID: compare with a matched PID to see the effect of the varying gain alone.",
  matched: "VG matched to this PID: k1 = kp·|Λ|ref, k2 = kd/|Λ|ref at the path's mean |Λ| along the plan, so VG equals the PID on average and only the variation of its gains differs.",
  explicit: "VG with your own k1, k2 (kp = k1/|Λ|, kd = k2·|Λ|).",
};
const LIVE_WINDOW = 600; // points per live plot: 20 s at 30 Hz

export class RunView {
  constructor(ui) {
    this.ui = ui;
    this.form = $("trial-form");
    this.waypoints = null; // {points_m, times_s} from the last good CSV
    this.lastBody = null;
    this.pendingCompare = null; // {first: TrialPublic} while the "other" trial runs
    this.previewPlot = new PathPlot($("preview-plot"), {
      title: "desired path (preview)", xLabel: "mm", yLabel: "mm",
      series: [{ label: "desired", color: COLORS.desired }, { label: "waypoints", color: "#6b7280", dash: [2, 3] }],
    });
    this.plots = new PlotGroup("live");
    const live = (title, yLabel, color) => this.plots.add({
      title, xLabel: "t (s)", yLabel, window: LIVE_WINDOW, series: [{ label: title, color }],
    });
    this.live = {
      error: live("tracking error", "mm", "#dc2626"),
      S: live("fluctuation index S", "m²", "#7c3aed"),
      S_osc: live("oscillation index S_osc", "m²", "#a21caf"),
      lam: live("|Λ|", "", "#0891b2"),
      kp: live("kp", "V/m", "#e8710a"),
      kd: live("kd", "V·s/m", "#16a34a"),
    };
    this.bind();
    this.fillDefaults(true);
    ui.on("status", (trial) => this.onStatus(trial));
    ui.on("sample", (s) => this.onSample(s));
    ui.on("token", () => this.preview());
    ui.onTab((tab) => this.plots.show(tab === "run"));
    this.onStatus(ui.trial);
  }

  // -- the form -------------------------------------------------------------------
  bind() {
    $("f-path").addEventListener("change", () => this.fillDefaults(true));
    for (const radio of this.form.controller) {
      radio.addEventListener("change", () => this.fillDefaults(false));
    }
    $("f-vg-rule").addEventListener("change", () => this.fillDefaults(false));
    $("reset-gains").addEventListener("click", () => this.fillDefaults(false));
    $("f-csv").addEventListener("change", () => this.loadCsv());
    this.form.addEventListener("input", () => this.schedulePreview());
    this.form.addEventListener("change", () => this.schedulePreview());
    this.form.addEventListener("submit", (event) => {
      event.preventDefault();
      this.start();
    });
    $("stop").addEventListener("click", () => this.stop());
    $("compare-other").addEventListener("click", () => this.runOther(false));
    $("compare-alt").addEventListener("click", () => this.runOther(true));
  }

  get kind() {
    return $("f-path").value;
  }

  get controller() {
    return this.form.controller.value;
  }

  /** How VG's k1, k2 are set ('paper', 'matched', 'explicit'); null for PID. */
  get vgRule() {
    return this.controller === "vg" ? $("f-vg-rule").value : null;
  }

  /** Prefill the path's parameters and the paper's gains (and its duration on a path change). */
  fillDefaults(pathChanged) {
    const d = this.ui.defaults.paths[this.kind];
    for (const el of document.querySelectorAll(".path-param")) {
      el.hidden = !el.dataset.kinds.split(" ").includes(this.kind);
    }
    if (pathChanged) {
      $("f-duration").value = d.duration_s;
      if (this.kind === "circle") $("f-radius").value = +(d.path.radius_m * 1000).toFixed(3);
      if (this.kind === "step") {
        ["f-dx", "f-dy", "f-dz"].forEach((id, k) => ($(id).value = +(d.path.displacement_m[k] * 1000).toFixed(3)));
      }
    }
    const rule = this.vgRule;
    $("vg-rule-row").hidden = rule === null;
    // Matched VG gains are built from a PID's: the form shows that PID's gains.
    const shown = rule === "matched" ? "pid" : this.controller;
    const box = $("gains");
    box.innerHTML = "";
    for (const [key, label] of GAINS[shown]) {
      const row = document.createElement("div");
      row.className = "row";
      const text = rule === "matched" ? `PID ${label}` : label;
      row.innerHTML = `<label for="g-${key}">${text}</label><input id="g-${key}" data-gain="${key}" type="number" step="any" min="0" max="${this.ui.defaults.limits.gain[1]}" required>`;
      const input = row.querySelector("input");
      input.value = d[shown][key];
      input.disabled = rule === "paper"; // Table 2's, as printed
      box.appendChild(row);
    }
    $("gains-hint").textContent = rule ? VG_RULES[rule] : "Gains prefilled from the paper's Table 2 for this path.";
    this.schedulePreview();
  }

  /** Fill the form with gains found elsewhere (a tune job): explicit gains on that path. */
  useGains(path, controller, gains) {
    $("f-path").value = path;
    this.fillDefaults(true);
    for (const radio of this.form.controller) radio.checked = radio.value === controller;
    if (controller === "vg") $("f-vg-rule").value = "explicit";
    this.fillDefaults(false);
    for (const [key, value] of Object.entries(gains)) {
      const input = $(`g-${key}`);
      if (input) input.value = +value.toPrecision(6);
    }
    $("gains-hint").textContent = "Gains from a tune job (lowest mean S on the simulated model).";
    this.schedulePreview();
  }

  async loadCsv() {
    const file = $("f-csv").files[0];
    this.waypoints = null;
    if (!file) return this.schedulePreview();
    try {
      this.waypoints = await api("POST", "/api/waypoints/parse", await file.text());
      this.setPlanStatus(`${file.name}: ${this.waypoints.count} waypoints read.`, "ok");
    } catch (err) {
      this.previewPlot.setData([[]]);
      this.setPlanStatus(`${file.name}: ${err.message}`, "bad");
      return;
    }
    this.schedulePreview();
  }

  /** Check every field against what the server allows; mark the bad ones. */
  validate() {
    let ok = true;
    for (const el of this.form.querySelectorAll(".field-error")) el.remove();
    for (const input of this.form.querySelectorAll("input[type=number]")) {
      if (input.closest("[hidden]")) continue;
      const v = input.value.trim() === "" ? NaN : Number(input.value);
      let problem = "";
      if (!Number.isFinite(v)) problem = "enter a number";
      else if (input.min !== "" && v < Number(input.min)) problem = `at least ${input.min}`;
      else if (input.max !== "" && v > Number(input.max)) problem = `at most ${input.max}`;
      input.classList.toggle("invalid", !!problem);
      input.setAttribute("aria-invalid", String(!!problem));
      if (problem) {
        ok = false;
        const msg = document.createElement("div");
        msg.className = "field-error";
        msg.textContent = `${input.getAttribute("aria-label") || input.labels[0]?.textContent || input.id}: ${problem}`;
        input.closest(".row").after(msg);
      }
    }
    if (this.kind === "waypoints" && !this.waypoints) {
      ok = false;
      this.setPlanStatus("Choose a waypoints CSV file first.", "bad");
    }
    return ok;
  }

  /** The form as the body of POST /api/trials. */
  body() {
    const num = (id) => Number($(id).value);
    const path = { kind: this.kind };
    if (this.kind === "circle") path.radius_m = num("f-radius") / 1000;
    if (this.kind === "step") path.displacement_m = ["f-dx", "f-dy", "f-dz"].map((id) => num(id) / 1000);
    if (this.kind === "waypoints" && this.waypoints) {
      path.points_m = this.waypoints.points_m;
      if (this.waypoints.times_s) path.times_s = this.waypoints.times_s;
    }
    const gains = {};
    const rule = this.vgRule;
    if (rule !== "paper") {
      for (const input of $("gains").querySelectorAll("input")) gains[input.dataset.gain] = Number(input.value);
    }
    const body = {
      path, controller: this.controller, gains, duration_s: num("f-duration"), rate_hz: num("f-rate"),
      error_source: $("f-source").value, record: $("f-record").checked,
    };
    if (rule) body.vg_gains = rule;
    return body;
  }

  schedulePreview() {
    clearTimeout(this._previewTimer);
    this._previewTimer = setTimeout(() => this.preview(), 250);
  }

  /** Plan the trial on the server (nothing moves): draw the path or say why it cannot run. */
  async preview() {
    if (!this.validate()) {
      $("start").disabled = true;
      return;
    }
    const seq = (this._previewSeq = (this._previewSeq || 0) + 1);
    try {
      const { record, ...body } = this.body();
      const plan = await api("POST", "/api/plan", body);
      if (seq !== this._previewSeq) return;
      const [axes, names] = mainPlane(plan.x_desired);
      this.previewPlot.opts.xLabel = `${names[0]} (mm)`;
      this.previewPlot.opts.yLabel = `${names[1]} (mm)`;
      const given = this.kind === "waypoints" && this.waypoints ? project(this.waypoints.points_m, axes) : [];
      this.previewPlot.setData([project(plan.x_desired, axes), given]);
      let gainsText = "";
      const from = plan.controller && plan.controller.gains_from;
      if (from && from.rule === "matched") {
        const g = plan.controller.gains;
        gainsText = ` VG matched at the plan's mean |Λ| ${from.lambda_ref.toFixed(2)}: k1 = ${g.k1.toPrecision(4)}, k2 = ${g.k2.toPrecision(3)}.`;
      }
      this.setPlanStatus(`Reachable: ${(plan.length_m * 1000).toFixed(1)} mm of path in ${plan.duration_s} s (${plan.steps.toLocaleString()} steps).${gainsText}`, "ok");
      this.planOk = true;
    } catch (err) {
      if (seq !== this._previewSeq) return;
      this.previewPlot.setData([[]]);
      if (err instanceof ApiError && err.status === 401) {
        // A server with a token: Start asks for it, then the preview runs again.
        this.setPlanStatus("The preview needs this server's token: press Start to enter it.", "info");
        this.planOk = null;
      } else {
        this.setPlanStatus(err.message, "bad");
        this.planOk = false;
      }
    }
    this.updateButtons();
  }

  setPlanStatus(text, kind) {
    const el = $("plan-status");
    el.textContent = text;
    el.className = `plan-status ${kind}`;
  }

  updateButtons() {
    $("start").disabled = this.ui.running || this.planOk === false;
    $("stop").disabled = !this.ui.running;
  }

  // -- commands -------------------------------------------------------------------
  async start(body = null) {
    if (!body) {
      if (!this.validate()) return;
      body = this.body();
    }
    try {
      const trial = await api("POST", "/api/trials", body);
      this.lastBody = body;
      // The telemetry socket may already have told more about this trial (a short one
      // can end before this answer arrives): never replace its news with this older one.
      if (!this.ui.trial || this.ui.trial.id !== trial.id) {
        this.ui.trial = trial;
        for (const plot of Object.values(this.live)) plot.clear();
      }
      this.onStatus(this.ui.trial);
      return trial;
    } catch (err) {
      this.ui.fail(err);
      return null;
    }
  }

  async stop() {
    if (!this.ui.trial) return;
    try {
      this.onStatus(await api("POST", `/api/trials/${this.ui.trial.id}/stop`));
    } catch (err) {
      this.ui.fail(err);
    }
  }

  /** The comparison in one click: the same path with the other controller, like for like
   *  (VG matched to this PID, or a PID at this VG trial's mean kp and kd), then the two
   *  compared. ``paper``: the other controller with the paper's Table 2 gains instead. */
  async runOther(paper) {
    const first = this.ui.trial;
    if (!first || !this.lastBody) return;
    this.pendingCompare = { first };
    if (!(await this.start(otherBody(first, this.lastBody, paper)))) this.pendingCompare = null;
  }

  // -- what the server says ---------------------------------------------------------
  onStatus(trial) {
    this.updateButtons();
    if (!trial) return;
    const state = $("trial-state");
    state.textContent = trial.status;
    state.className = `badge ${trial.status}`;
    $("trial-label").textContent = `${trial.id}: ${trial.spec.controller.toUpperCase()} on the ${trial.spec.path}`;
    $("trial-progress").value = trial.progress;
    const dl = $("trial-result");
    dl.innerHTML = "";
    const r = trial.result;
    const add = (k, v) => {
      dl.insertAdjacentHTML("beforeend", `<dt>${k}</dt><dd></dd>`);
      dl.lastElementChild.textContent = v;
    };
    if (r) {
      add("result", r.reason);
      add("mean S", r.mean_S == null ? "–" : `${r.mean_S.toExponential(3)} m²`);
      add("mean S_osc", r.mean_S_osc == null ? "–" : `${r.mean_S_osc.toExponential(3)} m²`);
      add("RMS error", r.rms_error_m == null ? "–" : `${(r.rms_error_m * 1000).toFixed(3)} mm`);
      add("max error", r.max_error_m == null ? "–" : `${(r.max_error_m * 1000).toFixed(3)} mm`);
      if (r.recording) add("recording", r.recording);
    }
    const btn = $("compare-other");
    const finished = ["completed", "stopped"].includes(trial.status) && trial.recording;
    if (finished && this.pendingCompare && this.pendingCompare.first.id !== trial.id) {
      const first = this.pendingCompare.first;
      this.pendingCompare = null;
      const [pid, vg] = first.spec.controller === "pid" ? [first, trial] : [trial, first];
      this.ui.compareView.show(pid.recording, vg.recording);
    }
    const other = trial.spec.controller === "pid" ? "VG" : "PID";
    btn.hidden = !finished || !this.lastBody || this.pendingCompare !== null;
    $("compare-alt-line").hidden = btn.hidden;
    if (!btn.hidden) {
      const like = trial.spec.controller === "pid"
        ? "VG matched to this PID"
        : `PID at this trial's mean gains (kp ${r.kp.mean.toPrecision(4)}, kd ${r.kd.mean.toPrecision(3)})`;
      btn.textContent = `Compare: run the same ${trial.spec.path} with ${like}`;
      btn.title = `Like for like: ${other} with the same average gains, so the comparison shows what the varying gain itself does.`;
      $("compare-alt").textContent = `with ${other} at the paper's gains (Table 2)`;
    }
    clearInterval(this._poll);
    if (this.ui.running) {
      this._poll = setInterval(async () => {
        try {
          const t = await api("GET", `/api/trials/${trial.id}`);
          $("trial-progress").value = t.progress;
        } catch {
          /* the status message will tell */
        }
      }, 300);
    }
  }

  onSample(s) {
    const t = s.t;
    this.live.error.append(t, [s.error_m * 1000]);
    this.live.S.append(t, [s.S]);
    this.live.S_osc.append(t, [s.S_osc]);
    this.live.lam.append(t, [s.lambda_norm]);
    this.live.kp.append(t, [s.kp]);
    this.live.kd.append(t, [s.kd]);
  }
}


/** The body of the "other" trial of a comparison (see ``RunView.runOther``). */
export function otherBody(first, lastBody, paper) {
  const other = first.spec.controller === "pid" ? "vg" : "pid";
  const body = { ...lastBody, controller: other, gains: {}, record: true };
  delete body.vg_gains;
  if (other === "vg") {
    body.vg_gains = paper ? "paper" : "matched";
    if (!paper) {
      const g = first.result.controller.gains;
      body.gains = { kp: g.kp, ki: g.ki, kd: g.kd }; // the PID that ran is the one to match
    }
  } else if (!paper) {
    const r = first.result;
    body.gains = { kp: r.kp.mean, ki: r.controller.gains.ki, kd: r.kd.mean };
  }
  return body;
}
