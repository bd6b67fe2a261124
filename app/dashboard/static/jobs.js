// The job table, kept current by server-sent events (no reload).
import { act, duration, el } from "./dashboard.js";

const tbody = document.getElementById("job-rows");
const empty = document.getElementById("no-jobs");
const live = document.getElementById("live");

function row(job) {
  const progress = el("progress", { max: "1" });
  progress.value = job.progress;
  return el("tr", { "data-job": job.id, class: `state-${job.state}` },
    el("td", {}, el("span", { class: `badge ${job.state}` }, job.state)),
    el("td", {}, job.stage),
    el("td", {}, progress, " ", el("span", { class: "pct" }, `${Math.round(job.progress * 100)}%`)),
    el("td", {}, job.studio), el("td", {}, job.kind),
    el("td", {}, duration(job.age_seconds)), el("td", {}, duration(job.duration_seconds)),
    el("td", {}, el("a", { href: `/dashboard/jobs/${job.id}` }, job.id.slice(0, 8))));
}

// The pager keeps the filters and changes only the page.
function pageUrl(number) {
  const query = new URLSearchParams(window.location.search);
  query.set("page", String(number));
  return `/dashboard/jobs?${query}`;
}

function showPager(table) {
  document.getElementById("job-count").textContent = table.total
    ? `Jobs ${table.first}–${table.last} of ${table.total} · page ${table.page} of ${table.pages}`
    : "0 jobs";
  const newer = document.getElementById("newer");
  const older = document.getElementById("older");
  newer.href = pageUrl(table.page - 1);
  newer.hidden = table.page <= 1;
  older.href = pageUrl(table.page + 1);
  older.hidden = table.page >= table.pages;
}

const source = new EventSource(`/dashboard/events/jobs${window.location.search}`);
source.addEventListener("open", () => live.classList.add("on"));
source.addEventListener("error", () => live.classList.remove("on"));
source.addEventListener("jobs", (event) => {
  const table = JSON.parse(event.data);
  tbody.replaceChildren(...table.items.map(row));
  empty.hidden = table.items.length > 0;
  showPager(table);
});

document.getElementById("diagnostic").addEventListener("submit", async (event) => {
  event.preventDefault();
  const form = new FormData(event.target);
  const kind = form.get("kind");
  const params = kind === "sleep" ? { seconds: Number(form.get("seconds")) } : {};
  await act("POST", "/dashboard/api/jobs", { kind, params });
});
