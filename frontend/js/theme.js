// Light and dark theme: the choice is remembered; without one, the system preference decides.
import { fill, icon } from "./dom.js";

const KEY = "htlab.theme";

export function current() {
  return document.documentElement.dataset.theme === "dark" ? "dark" : "light";
}

export function set(theme) {
  document.documentElement.dataset.theme = theme;
  try {
    localStorage.setItem(KEY, theme);
  } catch {
    /* storage disabled: the choice lasts for this page only */
  }
  document.dispatchEvent(new CustomEvent("themechange", { detail: theme }));
  paintButton();
}

function paintButton() {
  const btn = document.getElementById("theme-toggle");
  if (!btn) return;
  const next = current() === "dark" ? "light" : "dark";
  fill(btn, icon(next === "dark" ? "moon" : "sun"));
  btn.setAttribute("aria-label", `Switch to ${next} theme`);
  btn.title = `Switch to ${next} theme`;
}

export function init() {
  paintButton();
  const btn = document.getElementById("theme-toggle");
  if (btn) btn.addEventListener("click", () => set(current() === "dark" ? "light" : "dark"));
}
