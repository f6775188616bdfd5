// CSV beside every chart and table: links to the server's CSV files where they exist, otherwise a file
// made here from exactly the numbers the chart or table shows.
import { h, icon } from "./dom.js";

export function cell(v) {
  if (v === null || v === undefined) return "";
  if (typeof v === "boolean") return v ? "true" : "false";
  let s = String(v);
  if (/^[=+\-@\t\r]/.test(s) && typeof v === "string") s = `'${s}`; // keep spreadsheets from evaluating it
  return /[",\n\r]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
}

export function toCSV(columns, rows) {
  const lines = [columns.map(cell).join(",")];
  for (const r of rows) lines.push(columns.map((c) => cell(Array.isArray(r) ? r[columns.indexOf(c)] : r[c])).join(","));
  return `${lines.join("\n")}\n`;
}

export function safeName(name) {
  return String(name).replace(/[^A-Za-z0-9_.-]+/g, "-").replace(/^-+|-+$/g, "") || "htlab.csv";
}

export function download(filename, text, type = "text/csv") {
  const url = URL.createObjectURL(new Blob([text], { type }));
  const a = h("a", { href: url, download: safeName(filename) });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

/** The accessible name of a download control: its visible text first, then what it downloads
 *  ("Trials CSV, download every evaluation trial as CSV"), so speech input users can say what they see. */
export function downloadName(label, title) {
  return title ? `${label}, ${title.charAt(0).toLowerCase()}${title.slice(1)}` : label;
}

/** A "CSV" link to a server CSV file. */
export function csvLink(href, label = "CSV", title = "Download as CSV") {
  return h("a", { class: "btn sm ghost csv", href, download: "", title, "aria-label": downloadName(label, title) },
    icon("download"), label);
}

/** A "CSV" button that builds the file when clicked: make() -> {name, columns, rows}. */
export function csvButton(make, label = "CSV", title = "Download as CSV") {
  return h("button", {
    type: "button", class: "btn sm ghost csv", title, "aria-label": downloadName(label, title),
    onclick: () => {
      const { name, columns, rows } = make();
      download(name.endsWith(".csv") ? name : `${name}.csv`, toCSV(columns, rows));
    },
  }, icon("download"), label);
}
