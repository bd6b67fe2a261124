// One job: state, progress and log lines as they arrive; cancel and retry.
import { act, duration, el } from "./dashboard.js";

const root = document.getElementById("job");
const jobId = root.dataset.job;
const $ = (id) => document.getElementById(id);
const message = $("action-message");
const logList = $("job-log");
const seen = new Set([...logList.children].map((li) => li.dataset.id));

function show(job) {
  const state = $("job-state");
  state.textContent = job.state;
  state.className = `badge ${job.state}`;
  $("job-stage").textContent = job.stage;
  $("job-progress").value = job.progress;
  $("job-pct").textContent = `${Math.round(job.progress * 100)}%`;
  $("job-attempts").textContent = job.attempts;
  $("job-duration").textContent = duration(job.duration_seconds);
  // no error, no section: a succeeded job shows no empty red box
  const error = job.error_detail && Object.keys(job.error_detail).length ? job.error_detail : null;
  $("job-error-section").hidden = !error;
  $("job-error").textContent = error ? JSON.stringify(error, null, 2) : "";
  $("job-result").textContent = job.result ? JSON.stringify(job.result, null, 2) : "—";
  showActions(job);
}

// The buttons and the cancellation note follow the job's state, not the click: the note goes
// once the job has ended.
function showActions(job) {
  const active = job.state === "queued" || job.state === "running";
  $("cancel").hidden = !active || job.cancel_requested;
  $("retry").hidden = !(job.state === "failed" || job.state === "cancelled");
  $("cancel-note").hidden = !(active && job.cancel_requested);
  if (!active) message.textContent = "";
}

function connect() {
  const source = new EventSource(`/dashboard/events/jobs/${jobId}`);
  source.addEventListener("job", (event) => show(JSON.parse(event.data)));
  source.addEventListener("log", (event) => {
    const line = JSON.parse(event.data);
    if (seen.has(String(line.id))) return;
    seen.add(String(line.id));
    logList.append(el("li", { "data-id": line.id, class: line.level },
      el("time", {}, line.at.slice(11, 19)), " ", line.message));
    logList.scrollTop = logList.scrollHeight;
  });
  source.addEventListener("end", () => source.close());
}
connect();

$("cancel").addEventListener("click", async (event) => {
  event.target.disabled = true;
  try {
    showActions(await act("POST", event.target.dataset.url));
  } catch (error) {
    message.textContent = error.message;
  } finally {
    event.target.disabled = false;
  }
});

$("retry").addEventListener("click", async (event) => {
  try {
    const job = await act("POST", event.target.dataset.url);
    window.location.assign(`/dashboard/jobs/${job.id}`);
  } catch (error) {
    message.textContent = error.message;
  }
});
