// Small helpers that place plots (plot.js) into the dashboard's plot grid.
import { LinePlot, PathPlot } from "./plot.js";

/** A group of plots shown together (one per view); only one group is visible at a time. */
export class PlotGroup {
  constructor(name) {
    this.el = document.createElement("div");
    this.el.className = "plot-group";
    this.el.dataset.group = name;
    this.el.style.display = "contents";
    this.el.hidden = true;
    document.getElementById("plots").appendChild(this.el);
  }

  /** Add a LinePlot (or a PathPlot with path: true) in its own card. */
  add(opts, { wide = false, path = false, id = "" } = {}) {
    const card = document.createElement("div");
    card.className = wide ? "plot wide" : "plot";
    if (id) card.id = id;
    const canvas = document.createElement("canvas");
    canvas.setAttribute("aria-label", opts.title);
    card.appendChild(canvas);
    this.el.appendChild(card);
    return path ? new PathPlot(canvas, opts) : new LinePlot(canvas, opts);
  }

  show(visible) {
    this.el.hidden = !visible;
    this.el.style.display = visible ? "contents" : "none";
    if (visible) document.getElementById("plots").dataset.group = this.el.dataset.group;
  }
}

/** The two axes a 3-D path spans most (for drawing it flat): [[i, j], ["x", "y"]]. */
export function mainPlane(points) {
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (const p of points) {
    for (let k = 0; k < 3; k++) {
      lo[k] = Math.min(lo[k], p[k]);
      hi[k] = Math.max(hi[k], p[k]);
    }
  }
  const order = [0, 1, 2].sort((a, b) => hi[b] - lo[b] - (hi[a] - lo[a]));
  const axes = order.slice(0, 2).sort();
  return [axes, axes.map((k) => "xyz"[k])];
}

/** 3-D points (m) projected on two axes, in mm. */
export function project(points, [i, j]) {
  return points.map((p) => [p[i] * 1000, p[j] * 1000]);
}

export const COLORS = { pid: "#e8710a", vg: "#2563eb", desired: "#16a34a", a: "#e8710a", b: "#7c3aed" };
