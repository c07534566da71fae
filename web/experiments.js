// The Experiments view: build a grid (paths × controllers × gain presets, repeated, in
// randomised order) with a preview of its size and time, queue it, watch it (the current
// trial plays live in the 3-D scene like any trial), pause / resume / cancel, and read
// its summary: per condition the mean with its 95 % interval, per PID/VG pair the
// verdict, the figure, and the results as CSV or Parquet. Past experiments open from
// the list (they survive a server restart). Tuning runs `vgc tune` on the simulated
// model in the background; its gains go to the Run form or become a gain preset here.
import { api } from "./api.js";
import { esc } from "./html.js";

const $ = (id) => document.getElementById(id);
const ACTIVE = ["queued", "running"];
const POLL_MS = 1000;
const g3 = (v) => (v == null ? "–" : Number(v).toPrecision(3));
/** A mean over its 95 % interval (two lines, so that three columns fit the panel). */
const ci = (s) => (s.mean == null ? "–" : s.ci95[0] == null ? g3(s.mean)
  : `${g3(s.mean)}<br><small class="muted">[${g3(s.ci95[0])}, ${g3(s.ci95[1])}]</small>`);
const minutes = (s) => (s < 90 ? `${Math.round(s)} s` : `${(s / 60).toFixed(1)} min`);
/** Planning, opening the recording and the wall-clock pacing add roughly this per trial. */
const OVERHEAD_S = 0.6;

export class ExperimentsView {
  constructor(ui) {
    this.ui = ui;
    this.selected = null; // the experiment shown (ExperimentPublic with summary)
    this.list = [];
    this._previewTimer = null;
    this._pollTimer = null;
    this.customPresets = new Map(); // name -> a GainPresetIn (from a tune job)
    this.tuneEvents = null;
    $("tune-start").addEventListener("click", () => this.startTune());
    $("tune-cancel").addEventListener("click", () => this.cancelTune());
    for (const el of document.querySelectorAll("#exp-form input, #exp-form select")) {
      el.addEventListener("input", () => this.schedulePreview());
    }
    $("exp-form").addEventListener("submit", (event) => {
      event.preventDefault();
      this.start();
    });
    $("exp-pause").addEventListener("click", () => this.command("pause"));
    $("exp-resume").addEventListener("click", () => this.command("resume"));
    $("exp-cancel").addEventListener("click", () => this.command("cancel"));
    $("exp-list").addEventListener("change", () => {
      const id = $("exp-list").value;
      if (id) this.open(id);
    });
    ui.onTab((tab) => {
      if (tab === "experiments") {
        this.loadList();
        this.schedulePreview();
        if (this.selected) this.open(this.selected.id);
      }
    });
    ui.on("status", () => {
      if (ui.tab === "experiments" && this.selected && ACTIVE.includes(this.selected.status)) this.open(this.selected.id);
    });
  }

  /** The experiment the form describes (what POST /api/experiments takes). */
  body() {
    const ticked = (name) => [...document.querySelectorAll(`#exp-form input[name="${name}"]:checked`)].map((el) => el.value);
    const body = {
      name: $("exp-name").value.trim() || "experiment",
      grid: {
        paths: ticked("exp-path"),
        controllers: ticked("exp-controller"),
        gain_presets: ticked("exp-preset").map((v) => this.customPresets.get(v) || v),
        duration_s: Number($("exp-duration").value),
      },
      repeats: Number($("exp-repeats").value),
      order: $("exp-order").value,
      seed: Number($("exp-seed").value),
    };
    if ($("exp-noise").value !== "default") body.noise = $("exp-noise").value;
    return body;
  }

  schedulePreview() {
    clearTimeout(this._previewTimer);
    this._previewTimer = setTimeout(() => this.preview(), 200);
  }

  async preview() {
    const out = $("exp-preview");
    try {
      const p = await api("POST", "/api/experiments/preview", this.body());
      const wall = p.duration_s + p.runs * OVERHEAD_S;
      out.textContent = `${p.runs} trials (${p.conditions.length} conditions × ${this.body().repeats} repeats), ` +
        `${minutes(p.duration_s)} of trial time, about ${minutes(wall)} in all; ` +
        `${p.comparisons.length} PID/VG comparison${p.comparisons.length === 1 ? "" : "s"}.`;
      out.classList.remove("bad");
      $("exp-start").disabled = false;
    } catch (err) {
      out.textContent = err.message;
      out.classList.add("bad");
      $("exp-start").disabled = true;
    }
  }

  async start() {
    try {
      const e = await api("POST", "/api/experiments", this.body());
      this.ui.notify(`Experiment ${e.id} queued: ${e.runs} trials.`, "info");
      await this.loadList();
      this.show(e);
    } catch (err) {
      this.ui.fail(err);
    }
  }

  async command(what) {
    if (!this.selected) return;
    try {
      const e = await api("POST", `/api/experiments/${this.selected.id}/${what}`);
      this.ui.notify(`Experiment ${e.id}: ${e.message || e.status}.`, "info");
      this.show(e);
      this.loadList();
    } catch (err) {
      this.ui.fail(err);
    }
  }

  async loadList() {
    try {
      this.list = await api("GET", "/api/experiments");
    } catch (err) {
      return this.ui.fail(err);
    }
    const select = $("exp-list");
    select.innerHTML = `<option value="">${this.list.length ? "open a past experiment…" : "no experiments yet"}</option>` +
      this.list.slice().reverse().map((e) =>
        `<option value="${esc(e.id)}">${esc(e.name)} — ${esc(e.status)}, ${e.done}/${e.runs} (${esc(e.id)})</option>`).join("");
    select.value = this.selected ? this.selected.id : "";
  }

  async open(id) {
    try {
      this.show(await api("GET", `/api/experiments/${encodeURIComponent(id)}`));
    } catch (err) {
      this.ui.fail(err);
    }
  }

  show(e) {
    const first = !this.selected || this.selected.id !== e.id;
    this.selected = e;
    $("exp-current").hidden = false;
    $("exp-title").textContent = `${e.name} (${e.id})`;
    const badge = $("exp-status");
    badge.textContent = e.status;
    badge.className = `badge ${e.status}`;
    $("exp-progress").value = e.progress;
    const current = e.current ? ` — now ${e.trials ? e.trials[e.current.index].label : "run " + (e.current.index + 1)}, repeat ${e.current.repeat + 1}` : "";
    $("exp-progress-text").textContent = `${e.done} of ${e.runs} trials${current}`;
    $("exp-message").textContent = e.message || "";
    $("exp-pause").disabled = !ACTIVE.includes(e.status);
    $("exp-resume").disabled = !["paused", "interrupted"].includes(e.status);
    $("exp-cancel").disabled = !["queued", "running", "paused", "interrupted"].includes(e.status);
    this.renderSummary(e.summary);
    const base = `/api/experiments/${encodeURIComponent(e.id)}`;
    $("exp-csv").href = `${base}/results.csv`;
    $("exp-parquet").href = `${base}/results.parquet`;
    if (first || !ACTIVE.includes(e.status) || e.done !== this._figureDone) {
      this._figureDone = e.done;
      $("exp-figure").src = e.done ? `${base}/figure.png?done=${e.done}` : "";
      $("exp-figure-link").href = $("exp-figure").src;
      $("exp-figure").hidden = !e.done;
    }
    clearTimeout(this._pollTimer);
    if (ACTIVE.includes(e.status) && this.ui.tab === "experiments") {
      this._pollTimer = setTimeout(() => this.open(e.id), POLL_MS);
    }
  }

  // -- tuning ------------------------------------------------------------------------
  async startTune() {
    const body = { path: $("tune-path").value, controller: $("tune-controller").value, budget: Number($("tune-budget").value) };
    try {
      const job = await api("POST", "/api/tune", body);
      this.followTune(job);
    } catch (err) {
      this.ui.fail(err);
    }
  }

  async cancelTune() {
    if (!this.tuneJob) return;
    try {
      await api("POST", `/api/tune/${this.tuneJob.id}/cancel`);
    } catch (err) {
      this.ui.fail(err);
    }
  }

  /** Follow a job's Server-Sent Events until it ends. */
  followTune(job) {
    this.tuneJob = job;
    this.tuneEvents?.close();
    $("tune-results").innerHTML = "";
    $("tune-progress").hidden = false;
    $("tune-cancel").disabled = false;
    $("tune-start").disabled = true;
    const events = new EventSource(`/api/tune/${encodeURIComponent(job.id)}/events`);
    this.tuneEvents = events;
    events.onmessage = (msg) => this.showTune(JSON.parse(msg.data));
    events.onerror = () => {
      events.close();
      if (this.tuneJob?.status === "running") $("tune-status").textContent = "Lost the job's event stream; reopen the tab to see it.";
      $("tune-start").disabled = false;
    };
  }

  showTune(job) {
    this.tuneJob = job;
    $("tune-progress").value = job.fraction;
    const parts = Object.entries(job.progress).map(([c, p]) => `${c.toUpperCase()} ${p.used}/${p.budget ?? job.request.budget}` +
      (p.best_mean_S != null && isFinite(p.best_mean_S) ? `, best mean S ${g3(p.best_mean_S)} m²` : ""));
    $("tune-status").textContent = `${job.status}${job.status === "running" ? "" : ": " + job.message}${parts.length ? " — " + parts.join("; ") : ""}`;
    if (job.status === "running") return;
    this.tuneEvents?.close();
    $("tune-cancel").disabled = true;
    $("tune-start").disabled = false;
    const path = job.request.path;
    $("tune-results").innerHTML = Object.entries(job.results).map(([c, r]) => {
      const gains = Object.entries(r.gains).map(([k, v]) => `${k} ${g3(v)}`).join(", ");
      const score = r.mean_S == null ? "no gain set qualified" : `mean S ${g3(r.mean_S)} m² (the paper's: ${g3(r.start_mean_S)})`;
      return `<li><b>${c.toUpperCase()} on the ${esc(path)}:</b> ${esc(gains)}; ${esc(score)}
        <button type="button" class="link" data-use="${c}">use in the Run form</button></li>`;
    }).join("");
    for (const btn of $("tune-results").querySelectorAll("[data-use]")) {
      btn.addEventListener("click", () => {
        this.ui.runView.useGains(path, btn.dataset.use, job.results[btn.dataset.use].gains);
        this.ui.selectTab("run");
      });
    }
    if (Object.keys(job.results).length) this.addTunedPreset(job);
  }

  /** A gain preset from the job's results (each controller its own gains), ticked. */
  addTunedPreset(job) {
    const which = Object.keys(job.results).length === 2 ? "" : `${Object.keys(job.results)[0].toUpperCase()} `;
    const name = `tuned ${which}${job.request.path} (${job.id})`;
    const preset = { name: `tuned ${which}${job.request.path}` };
    if (job.results.pid) preset.pid = job.results.pid.gains;
    if (job.results.vg) {
      preset.vg = job.results.vg.gains;
      preset.vg_gains = "explicit";
    }
    this.customPresets.set(name, preset);
    const label = document.createElement("label");
    label.title = "gains found by the tune job (VG's and PID's own)";
    label.innerHTML = `<input type="checkbox" name="exp-preset" value="${esc(name)}" checked> ${esc(preset.name)}`;
    label.querySelector("input").addEventListener("input", () => this.schedulePreview());
    $("exp-presets").appendChild(label);
    this.schedulePreview();
  }

  renderSummary(summary) {
    if (!summary) return;
    const rows = summary.conditions.map((c) => `<tr>
      <td class="${c.controller}">${esc(c.label)}</td><td class="num">${c.mean_S.n}</td>
      <td class="num">${ci(c.mean_S)}</td><td class="num">${ci(c.mean_S_osc)}</td>
      <td class="num">${ci(c.rms_error_m)}</td></tr>`).join("");
    $("exp-table").innerHTML = `<thead><tr><th>Condition</th><th class="num">n</th>
      <th class="num" title="mean fluctuation index, m², mean [95 % CI]">Mean S (m²)</th>
      <th class="num" title="mean oscillation index, m², mean [95 % CI]">Mean S<sub>osc</sub> (m²)</th>
      <th class="num" title="RMS tracking error, m, mean [95 % CI]">RMS error (m)</th></tr></thead><tbody>${rows}</tbody>`;
    $("exp-verdicts").innerHTML = summary.comparisons.map((p) => `<li><b>${esc(p.b_label)} vs ${esc(p.a_label)}:</b>
      ${esc(p.verdict)} <span class="muted">(mean S; S<sub>osc</sub>: ${esc(p.mean_S_osc.verdict)}; RMS error: ${esc(p.rms_error_m.verdict)}; ${esc(p.mean_S.method || "no interval yet")})</span></li>`).join("") ||
      "<li class=\"muted\">No pair of conditions differs only in the controller: no verdict.</li>";
    const warnings = summary.warnings || [];
    $("exp-warnings").hidden = !warnings.length;
    $("exp-warnings").innerHTML = warnings.map((w) => `<li>${esc(w)}</li>`).join("");
  }
}
