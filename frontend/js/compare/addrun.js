// Compare's "Add a run…": a search box over every run on the server, not a menu of the latest few. Each keystroke
// asks GET /api/runs?q=… (every word a substring of the label or the preset, or a run's id: "12", "#12"; newest
// first, one page of SHOWN), the last answer wins, and the matches open as an ARIA 1.2 combobox's listbox: ↓ ↑ move,
// Enter adds, Escape closes. The line under it says how many match; a failed search is an error notice there.
import { api } from "../api.js";
import { fill, h } from "../dom.js";

export const SHOWN = 20;

/** The box; `compared()` -> ids already in the comparison (shown, not addable), `onPick(id)` adds one. */
export function addRunBox({ compared, onPick }) {
  const input = h("input", { type: "search", id: "add-run", role: "combobox", autocomplete: "off", maxlength: 64,
    placeholder: "Add a run: label, preset or #id…", "aria-autocomplete": "list", "aria-expanded": "false",
    "aria-controls": "add-run-list", "aria-describedby": "add-run-status" });
  const list = h("ul", { id: "add-run-list", role: "listbox", class: "combo-list", "aria-label": "Runs that match", hidden: true });
  const status = h("div", { id: "add-run-status", class: "small muted", "aria-live": "polite" });
  const error = h("div", { id: "add-run-error", role: "alert" });
  const box = h("div", { class: "combo" }, input, list);
  let items = [];
  let active = -1;
  let seq = 0;
  let timer = null;

  const addable = (r) => !compared().includes(r.id);
  function setOpen(open) {
    list.hidden = !open;
    input.setAttribute("aria-expanded", open ? "true" : "false");
    if (!open) setActive(-1);
  }
  function setActive(i) {
    active = i;
    [...list.children].forEach((li, k) => li.setAttribute("aria-selected", k === i ? "true" : "false"));
    if (i >= 0 && list.children[i]) {
      input.setAttribute("aria-activedescendant", list.children[i].id);
      list.children[i].scrollIntoView({ block: "nearest" });
    } else {
      input.removeAttribute("aria-activedescendant");
    }
  }
  function pick(r) {
    if (!r || !addable(r)) return;
    onPick(r.id);
    input.value = "";
    setOpen(false);
    fill(status, `Added run #${r.id}.`);
  }

  function paint(res, q) {
    items = res.items;
    fill(list, ...items.map((r, i) => h("li", { role: "option", id: `add-run-opt-${r.id}`, "aria-selected": "false",
      "aria-disabled": addable(r) ? null : "true", dataset: { run: String(r.id) },
      onmousedown: (e) => e.preventDefault(), // keep the focus in the box
      onclick: () => pick(r), onmousemove: () => { if (active !== i) setActive(i); } },
    h("span", { class: "t" }, `#${r.id} ${r.label || r.preset || "custom"}`),
    h("span", { class: "small faint" }, ` · ${r.team.text} · seed ${r.seed} · ${r.status}${addable(r) ? "" : " · compared"}`))));
    const many = res.total > items.length;
    const one = res.total === 1;
    status.textContent = !res.total ? `No run matches “${q}”.`
      : `${many ? `The newest ${items.length} of ${res.total.toLocaleString()}` : res.total.toLocaleString()} run${one ? "" : "s"}`
        + `${q ? ` match${one ? "es" : ""} “${q}”` : " on the server, newest first"}${many ? "; type more to narrow" : ""}.`;
    setOpen(items.length > 0 && document.activeElement === input);
  }

  async function search() {
    const mine = ++seq;
    const q = input.value.trim();
    try {
      const res = await api.runs({ q, limit: SHOWN, sort: "-id" });
      if (mine !== seq) return;
      fill(error);
      paint(res, q);
    } catch (e) {
      if (mine !== seq || e.name === "AbortError") return;
      setOpen(false);
      fill(error, h("p", { class: "notice err", style: { margin: "6px 0 0" } },
        `Could not search the runs: ${e.detail || e.message}`));
    }
  }
  function schedule(ms = 200) {
    clearTimeout(timer);
    timer = setTimeout(search, ms);
  }

  input.addEventListener("input", () => schedule());
  input.addEventListener("focus", () => schedule(0));
  input.addEventListener("blur", () => setTimeout(() => setOpen(false), 100));
  input.addEventListener("keydown", (e) => {
    const open = !list.hidden;
    if (e.key === "ArrowDown" || e.key === "ArrowUp") {
      e.preventDefault();
      if (!open) {
        if (items.length) setOpen(true);
        return;
      }
      const d = e.key === "ArrowDown" ? 1 : -1;
      setActive(items.length ? (active + d + items.length) % items.length : -1);
    } else if (e.key === "Enter") {
      if (open && active >= 0) {
        e.preventDefault();
        pick(items[active]);
      }
    } else if (e.key === "Escape") {
      if (open) {
        e.preventDefault();
        setOpen(false);
      }
    }
  });

  return { el: h("div", { class: "field add-run" }, h("label", { for: "add-run" }, "Add a run"), box, status, error),
    stop: () => { clearTimeout(timer); seq += 1; } };
}
