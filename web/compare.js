// The Compare view: two recordings in the paper's figure layout (both actual paths over
// the desired path, S(k), |Λ|, kp, kd), the headline numbers of `vgc compare`, exports,
// and both trials replayed together in 3-D (B as a translucent ghost).
import { api } from "./api.js";
import { esc } from "./html.js";
import { COLORS, PlotGroup, mainPlane, project } from "./plots.js";

const $ = (id) => document.getElementById(id);
const ratio = (v) => (v == null ? "" : ` (${v.toPrecision(3)}× A)`);
const q = (a, b) => `a=${encodeURIComponent(a)}&b=${encodeURIComponent(b)}`;

export class CompareView {
  constructor(ui, replay) {
    this.ui = ui;
    this.replay = replay;
    this.recordings = [];
    this.current = null; // {a, b, series: [sa, sb], axes}
    this.plots = new PlotGroup("compare");
    const two = (title, yLabel) => this.plots.add({
      title, xLabel: "t (s)", yLabel,
      series: [{ label: "A", color: COLORS.a }, { label: "B", color: COLORS.b }],
    });
    this.figure = {
      paths: this.plots.add({
        title: "tip paths", xLabel: "mm", yLabel: "mm",
        series: [{ label: "desired", color: COLORS.desired, dash: [5, 4] }, { label: "A", color: COLORS.a }, { label: "B", color: COLORS.b }],
      }, { wide: true, path: true, id: "cmp-paths" }),
      S: two("fluctuation index S", "m²"),
      S_osc: two("oscillation index S_osc", "m²"),
      lam: two("|Λ|", ""),
      kp: two("kp", "V/m"),
      kd: two("kd", "V·s/m"),
    };
    $("cmp-run").addEventListener("click", () => this.show($("cmp-a").value, $("cmp-b").value));
    $("cmp-last").addEventListener("click", () => this.lastPair());
    $("cmp-control").addEventListener("click", () => this.runControl());
    $("cmp-replay").addEventListener("click", () => this.current && this.replay.open([this.current.a, this.current.b]));
    replay.timeListeners.push((t) => this.onTime(t));
    replay.closeListeners.push(() => this.onTime(null));
    ui.onTab((tab) => {
      this.plots.show(tab === "compare");
      if (tab === "compare") this.refreshList();
    });
  }

  async refreshList() {
    try {
      this.setRecordings(await api("GET", "/api/recordings"));
    } catch (err) {
      this.ui.fail(err);
    }
  }

  setRecordings(rows) {
    this.recordings = rows;
    for (const id of ["cmp-a", "cmp-b"]) {
      const select = $(id);
      const keep = select.value;
      select.innerHTML = rows.map((r) => `<option value="${esc(r.name)}">${esc(r.controller.toUpperCase())} ${esc(r.path_kind)} — ${esc(r.name)}</option>`).join("");
      if (rows.some((r) => r.name === keep)) select.value = keep;
    }
    const paths = [...new Set(rows.map((r) => r.path_kind))].sort();
    const sel = $("cmp-last-path");
    const keep = sel.value;
    sel.innerHTML = paths.map((p) => `<option>${esc(p)}</option>`).join("");
    if (paths.includes(keep)) sel.value = keep;
  }

  /** The newest completed PID and VG recordings on the chosen path. */
  lastPair() {
    const path = $("cmp-last-path").value;
    const newest = (ctrl) => this.recordings.find((r) => r.path_kind === path && r.controller === ctrl && r.status === "completed");
    const pid = newest("pid");
    const vg = newest("vg");
    if (!pid || !vg) {
      this.ui.notify(`There is no completed ${!pid ? "PID" : "VG"} recording on the ${path} yet: run one first.`);
      return;
    }
    this.show(pid.name, vg.name);
  }

  /** Compare recording b against a (a is the baseline), and replay both in 3-D. */
  async show(a, b) {
    this.ui.selectTab("compare");
    if (!a || !b) return this.ui.notify("Pick two recordings to compare.");
    if (a === b) return this.ui.notify("Pick two different recordings: A and B are the same file.");
    await this.refreshList();
    $("cmp-a").value = a;
    $("cmp-b").value = b;
    let result, sa, sb;
    const replayed = this.replay.open([a, b]); // in parallel with the numbers
    try {
      [result, sa, sb] = await Promise.all([
        api("GET", `/api/compare?${q(a, b)}`),
        api("GET", `/api/recordings/${encodeURIComponent(a)}/series?points=3000`),
        api("GET", `/api/recordings/${encodeURIComponent(b)}/series?points=3000`),
      ]);
    } catch (err) {
      await replayed;
      return this.ui.fail(err);
    }
    this.renderNumbers(result, a, b);
    const [axes, names] = mainPlane(sa.x_desired);
    this.current = { a, b, series: [sa, sb], axes, result };
    const paths = this.figure.paths;
    paths.opts.xLabel = `${names[0]} (mm)`;
    paths.opts.yLabel = `${names[1]} (mm)`;
    paths.setData([project(sa.x_desired, axes), project(sa.x_actual, axes), project(sb.x_actual, axes)]);
    const label = (s, side) => `${side}: ${s.stats.controller.toUpperCase()}`;
    for (const [key, plot] of Object.entries(this.figure)) {
      if (key === "paths") continue;
      plot.series[0].label = label(sa, "A");
      plot.series[1].label = label(sb, "B");
    }
    paths.series[1].label = label(sa, "A");
    paths.series[2].label = label(sb, "B");
    const pair = (k) => [{ x: sa.t, y: sa[k] }, { x: sb.t, y: sb[k] }];
    this.figure.S.setData(sa.t_S, [{ x: sa.t_S, y: sa.S }, { x: sb.t_S, y: sb.S }]);
    this.figure.S_osc.setData(sa.t_S, [{ x: sa.t_S, y: sa.S_osc }, { x: sb.t_S, y: sb.S_osc }]);
    this.figure.lam.setData(sa.t, pair("lambda_norm"));
    this.figure.kp.setData(sa.t, pair("kp"));
    this.figure.kd.setData(sa.t, pair("kd"));
    await replayed;
    this.onTime(this.replay.active ? this.replay.state.t : null);
  }

  /** Run the control trial for B (a PID at B's mean kp and kd on B's path), then
   *  compare it (as A) with B: what is left is what the varying gain itself does. */
  async runControl() {
    if (!this.current) return;
    const { b, result } = this.current;
    let body;
    try {
      body = await api("GET", `/api/recordings/${encodeURIComponent(b)}/control-trial`);
    } catch (err) {
      return this.ui.fail(err);
    }
    const run = this.ui.runView;
    run.pendingCompare = { first: { id: `recording ${b}`, spec: { controller: result.b.controller }, recording: b } };
    this.ui.selectTab("run");
    if (!(await run.start(body))) run.pendingCompare = null;
  }

  renderNumbers(r, a, b) {
    // The headline and its sentence come from the server (vgc_core.reduction), so the
    // dashboard, `vgc compare` and the report say the same thing.
    const h = r.headline;
    const head = $("cmp-headline");
    const cls = h.better == null ? "even" : h.better ? "better" : "worse";
    head.innerHTML = `<strong class="${cls}" id="cmp-reduction"></strong><span id="cmp-caption"></span>`;
    $("cmp-reduction").textContent = h.figure || "–";
    $("cmp-caption").textContent = `${h.caption}, aligned on ${r.aligned_on}`;
    head.title = h.sentence;
    $("cmp-headline-osc").textContent = `Oscillation only: ${r.headline_osc.sentence}`;
    const list = $("cmp-warnings");
    list.innerHTML = "";
    for (const w of r.warnings) {
      const li = document.createElement("li");
      li.textContent = w;
      list.appendChild(li);
    }
    list.hidden = r.warnings.length === 0;
    const stiff = r.warnings.some((w) => w.includes("mostly stiffness"));
    $("cmp-control-line").hidden = !stiff || r.b.controller !== "vg";
    const mm = (v) => (v * 1000).toFixed(3);
    const rows = [
      ["", "A", "B"],
      ["controller", r.a.controller.toUpperCase(), r.b.controller.toUpperCase()],
      ["path", r.a.path_kind, r.b.path_kind],
      ["status", r.a.status, r.b.status],
      ["duration (s)", r.a.duration_s.toFixed(2), r.b.duration_s.toFixed(2)],
      ["mean S (m²)", r.a.mean_S?.toExponential(3) ?? "–", r.b.mean_S?.toExponential(3) ?? "–"],
      ["mean S_osc (m²)", r.a.mean_S_osc?.toExponential(3) ?? "–", r.b.mean_S_osc?.toExponential(3) ?? "–"],
      ["mean kp (V/m)", r.a.kp.mean?.toPrecision(4) ?? "–", `${r.b.kp.mean?.toPrecision(4) ?? "–"}${ratio(r.gain_ratio.kp)}`],
      ["mean kd (V·s/m)", r.a.kd.mean?.toPrecision(3) ?? "–", `${r.b.kd.mean?.toPrecision(3) ?? "–"}${ratio(r.gain_ratio.kd)}`],
      ["RMS error (mm)", mm(r.a.rms_error_m), mm(r.b.rms_error_m)],
      ["max error (mm)", mm(r.a.max_error_m), mm(r.b.max_error_m)],
      ["|Λ| min–max", `${r.a.lambda_norm.min.toFixed(2)}–${r.a.lambda_norm.max.toFixed(2)}`, `${r.b.lambda_norm.min.toFixed(2)}–${r.b.lambda_norm.max.toFixed(2)}`],
    ];
    $("cmp-table").innerHTML = rows.map((row, i) => `<tr>${row.map((c) => (i === 0 ? `<th>${esc(c)}</th>` : `<td>${esc(c)}</td>`)).join("")}</tr>`).join("");
    $("cmp-export").hidden = false;
    $("cmp-png").href = `/api/compare.png?${q(a, b)}`;
    $("cmp-png").download = `compare_${a.replace(/\.mcap$/, "")}_vs_${b.replace(/\.mcap$/, "")}.png`;
    $("cmp-csv").href = `/api/compare.csv?${q(a, b)}`;
    const json = new Blob([JSON.stringify(r, null, 2)], { type: "application/json" });
    $("cmp-json").href = URL.createObjectURL(json);
    $("cmp-json").download = `compare_${a.replace(/\.mcap$/, "")}_vs_${b.replace(/\.mcap$/, "")}.json`;
  }

  /** Cursors and markers at the shared replay time. */
  onTime(t) {
    if (!this.current) return;
    for (const [key, plot] of Object.entries(this.figure)) if (key !== "paths") plot.setCursor(t);
    if (t == null) return this.figure.paths.setMarkers([null, null, null]);
    const at = (s) => {
      let i = s.t.findIndex((v) => v > t);
      i = i < 0 ? s.t.length - 1 : Math.max(0, i - 1);
      return project([s.x_actual[i]], this.current.axes)[0];
    };
    const [sa, sb] = this.current.series;
    this.figure.paths.setMarkers([null, at(sa), at(sb)]);
  }
}
