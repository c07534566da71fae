// The Recordings view: a sortable, filterable table of every recording; replay one in
// the 3-D scene with its signals plotted under a cursor that follows the timeline;
// notes and tags edited in place (kept by the server beside the files) and a tag
// filter; download; delete (with confirmation); tick two to compare.
import { api } from "./api.js";
import { esc } from "./html.js";
import { PlotGroup } from "./plots.js";

const $ = (id) => document.getElementById(id);
const fmtS = (v) => (v == null ? "–" : v.toExponential(2));
const pad = (n) => String(n).padStart(2, "0");
/** "12-12 22:35" (local time; the full name and date are in the row's tooltip). */
const stamp = (d) => `${pad(d.getMonth() + 1)}-${pad(d.getDate())} ${pad(d.getHours())}:${pad(d.getMinutes())}`;

export class RecordingsView {
  constructor(ui, replay) {
    this.ui = ui;
    this.replay = replay;
    this.rows = [];
    this.sort = { key: "start_time", dir: -1 };
    this.ticked = new Set();
    this.replaying = null; // the name being replayed from this view
    this.plots = new PlotGroup("replay");
    const plot = (title, yLabel, color) => this.plots.add({ title, xLabel: "t (s)", yLabel, series: [{ label: title, color }] });
    this.signals = {
      error: plot("tracking error", "mm", "#dc2626"),
      S: plot("fluctuation index S", "m²", "#7c3aed"),
      lam: plot("|Λ|", "", "#0891b2"),
      kp: plot("kp", "V/m", "#e8710a"),
      kd: plot("kd", "V·s/m", "#16a34a"),
    };
    this.editing = null; // the name whose notes and tags are being edited
    for (const id of ["rec-search", "rec-path", "rec-controller", "rec-status", "rec-tag"]) {
      $(id).addEventListener("input", () => this.render());
    }
    for (const th of document.querySelectorAll("#rec-table th[data-key]")) {
      th.addEventListener("click", () => this.sortBy(th.dataset.key));
    }
    $("rec-refresh").addEventListener("click", () => this.load());
    $("rec-compare").addEventListener("click", () => {
      const [a, b] = [...this.ticked];
      ui.compareView.show(a, b);
    });
    replay.timeListeners.push((t) => {
      if (this.replaying) for (const p of Object.values(this.signals)) p.setCursor(t);
    });
    replay.closeListeners.push(() => {
      this.replaying = null;
      for (const p of Object.values(this.signals)) p.clear();
      this.render();
    });
    ui.onTab((tab) => {
      this.plots.show(tab === "recordings");
      if (tab === "recordings") this.load();
    });
    ui.on("status", (trial) => {
      if (trial && ["completed", "stopped", "aborted"].includes(trial.status)) this.load();
    });
  }

  async load() {
    try {
      this.rows = await api("GET", "/api/recordings");
    } catch (err) {
      return this.ui.fail(err);
    }
    for (const name of [...this.ticked]) if (!this.rows.some((r) => r.name === name)) this.ticked.delete(name);
    this.fillFilter("rec-path", "any path", this.rows.map((r) => r.path_kind));
    this.fillFilter("rec-status", "any status", this.rows.map((r) => r.status));
    this.fillFilter("rec-tag", "any tag", this.rows.flatMap((r) => r.tags || []));
    this.render();
    this.ui.compareView?.setRecordings(this.rows);
  }

  fillFilter(id, anyLabel, values) {
    const select = $(id);
    const keep = select.value;
    select.innerHTML = `<option value="">${anyLabel}</option>` + [...new Set(values)].sort().map((v) => `<option>${esc(v)}</option>`).join("");
    select.value = keep;
  }

  sortBy(key) {
    this.sort = { key, dir: this.sort.key === key ? -this.sort.dir : key === "start_time" ? -1 : 1 };
    for (const th of document.querySelectorAll("#rec-table th[data-key]")) {
      th.removeAttribute("aria-sort");
      if (th.dataset.key === key) th.setAttribute("aria-sort", this.sort.dir > 0 ? "ascending" : "descending");
    }
    this.render();
  }

  visible() {
    const q = $("rec-search").value.trim().toLowerCase();
    const path = $("rec-path").value;
    const ctrl = $("rec-controller").value;
    const status = $("rec-status").value;
    const tag = $("rec-tag").value;
    const { key, dir } = this.sort;
    const text = (r) => `${r.name}\n${r.notes || ""}\n${r.condition || ""}`.toLowerCase();
    return this.rows
      .filter((r) => (!q || text(r).includes(q)) && (!path || r.path_kind === path)
        && (!ctrl || r.controller === ctrl) && (!status || r.status === status)
        && (!tag || (r.tags || []).includes(tag)))
      .sort((a, b) => {
        const x = a[key], y = b[key];
        if (x == null && y == null) return 0;
        if (x == null) return 1;
        if (y == null) return -1;
        return (x < y ? -1 : x > y ? 1 : 0) * dir;
      });
  }

  render() {
    const body = document.querySelector("#rec-table tbody");
    const rows = this.visible();
    body.innerHTML = "";
    for (const r of rows) {
      const tr = document.createElement("tr");
      tr.dataset.name = r.name;
      const incomplete = r.status !== "completed" && r.status !== "stopped" || r.problem;
      if (incomplete) tr.classList.add("incomplete");
      if (this.ticked.has(r.name)) tr.classList.add("selected");
      const started = new Date(r.start_time);
      tr.title = `${r.name}\nstarted ${started.toLocaleString()}` + (r.problem ? `\n⚠ ${r.problem}` : "")
        + (r.condition ? `\nexperiment ${r.experiment}: ${r.condition}` : "") + (r.notes ? `\nnotes: ${r.notes}` : "");
      tr.innerHTML = `
        <td><input type="checkbox" aria-label="tick ${esc(r.name)} to compare" ${this.ticked.has(r.name) ? "checked" : ""}> ${stamp(started)}</td>
        <td>${esc(r.path_kind)}</td>
        <td class="ctrl-${esc(r.controller)}">${esc(r.controller.toUpperCase())}</td>
        <td class="num">${r.duration_s == null ? "–" : r.duration_s.toFixed(2)}</td>
        <td class="num">${fmtS(r.mean_S)}</td>
        <td>${esc(r.status)}${r.problem ? " ⚠" : ""}</td>
        <td class="tags">${(r.tags || []).map((t) => `<span class="tag">${esc(t)}</span>`).join("")}<button type="button" class="link edit${r.notes ? " has-notes" : ""}" data-act="edit" title="${r.notes ? "notes: " + esc(r.notes) : "add notes and tags"}" aria-label="notes and tags of ${esc(r.name)}">✎</button></td>
        <td class="actions">
          <button type="button" data-act="replay" title="replay in the 3-D scene" aria-label="replay ${esc(r.name)}">${this.replaying === r.name ? "▶ on" : "▶"}</button>
          <a class="button" href="/api/recordings/${encodeURIComponent(r.name)}/download" download title="download the MCAP file (opens in Foxglove)" aria-label="download ${esc(r.name)}">⤓</a>
          <button type="button" class="danger" data-act="delete" title="delete this recording" aria-label="delete ${esc(r.name)}">✕</button>
        </td>`;
      tr.querySelector("input").addEventListener("change", (e) => this.tick(r.name, e.target.checked));
      tr.querySelector('[data-act="replay"]').addEventListener("click", () => this.play(r.name));
      tr.querySelector('[data-act="delete"]').addEventListener("click", () => this.remove(r.name));
      tr.querySelector('[data-act="edit"]').addEventListener("click", () => {
        this.editing = this.editing === r.name ? null : r.name;
        this.render();
      });
      body.appendChild(tr);
      if (this.editing === r.name) body.appendChild(this.editor(r));
    }
    $("rec-count").textContent = `${rows.length} of ${this.rows.length} recordings shown; ⚠ marks an incomplete or damaged file.`;
    $("rec-compare").disabled = this.ticked.size !== 2;
  }

  /** The row under a recording that edits its notes and tags. */
  editor(r) {
    const tr = document.createElement("tr");
    tr.className = "editor";
    tr.innerHTML = `<td colspan="8">
      <label for="rec-notes-edit">Notes</label>
      <textarea id="rec-notes-edit" rows="2" maxlength="10000">${esc(r.notes || "")}</textarea>
      <label for="rec-tags-edit">Tags (comma-separated)</label>
      <input id="rec-tags-edit" type="text" value="${esc((r.tags || []).join(", "))}">
      <div class="buttons"><button type="button" class="primary" id="rec-edit-save">Save</button>
      <button type="button" id="rec-edit-cancel">Cancel</button></div></td>`;
    tr.querySelector("#rec-edit-cancel").addEventListener("click", () => {
      this.editing = null;
      this.render();
    });
    tr.querySelector("#rec-edit-save").addEventListener("click", () => this.save(r.name));
    return tr;
  }

  async save(name) {
    const notes = $("rec-notes-edit").value;
    const tags = $("rec-tags-edit").value.split(",").map((t) => t.trim()).filter((t) => t);
    try {
      const row = await api("PATCH", `/api/recordings/${encodeURIComponent(name)}`, { notes, tags });
      const i = this.rows.findIndex((x) => x.name === name);
      if (i >= 0) this.rows[i] = { ...this.rows[i], notes: row.notes, tags: row.tags };
      this.editing = null;
      this.fillFilter("rec-tag", "any tag", this.rows.flatMap((x) => x.tags || []));
      this.render();
      this.ui.notify(`Saved the notes and tags of ${name}.`, "info");
    } catch (err) {
      this.ui.fail(err);
    }
  }

  tick(name, on) {
    if (on) {
      this.ticked.add(name);
      while (this.ticked.size > 2) this.ticked.delete(this.ticked.values().next().value);
    } else this.ticked.delete(name);
    this.render();
  }

  async play(name) {
    // The plots' series and the 3-D replay load in parallel (each reads the file once).
    const seriesCall = api("GET", `/api/recordings/${encodeURIComponent(name)}/series?points=3000`);
    const opened = await this.replay.open([name]);
    let series;
    try {
      series = await seriesCall;
    } catch (err) {
      return this.ui.fail(err);
    }
    if (!opened) return;
    this.replaying = name;
    const t = series.t;
    this.signals.error.setData(t, [series.error_m.map((v) => (v == null ? null : v * 1000))]);
    this.signals.S.setData(series.t_S, [series.S]);
    this.signals.lam.setData(t, [series.lambda_norm]);
    this.signals.kp.setData(t, [series.kp]);
    this.signals.kd.setData(t, [series.kd]);
    for (const p of Object.values(this.signals)) p.setCursor(0);
    this.render();
  }

  async remove(name) {
    if (!window.confirm(`Delete the recording ${name}? This cannot be undone.`)) return;
    try {
      if (this.replaying === name) await this.replay.close();
      await api("DELETE", `/api/recordings/${encodeURIComponent(name)}`);
      this.ui.notify(`Deleted ${name}.`, "info");
    } catch (err) {
      this.ui.fail(err);
    }
    this.load();
  }
}
