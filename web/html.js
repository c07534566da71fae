// Text into HTML: every name that reaches innerHTML (recording names, paths) goes through here.

/** The text with &, <, > and " escaped. */
export const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);
