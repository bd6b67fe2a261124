// Promote a version to production after an explicit confirmation naming both versions.
import { act } from "./dashboard.js";

const box = document.getElementById("confirm");
const text = document.getElementById("confirm-text");
const message = document.getElementById("action-message");
let pending = null;

for (const button of document.querySelectorAll("button.promote")) {
  button.addEventListener("click", () => {
    const current = button.dataset.current ? Number(button.dataset.current) : null;
    pending = { model: button.dataset.model, version: Number(button.dataset.version), current };
    text.textContent = current === null
      ? `Point production at version ${pending.version}? Synthesis requests by "production" will use it at once.`
      : `Move production from version ${current} to version ${pending.version}? Synthesis requests by "production" will use it at once.`;
    box.hidden = false;
  });
}

document.getElementById("confirm-no").addEventListener("click", () => { box.hidden = true; pending = null; });
document.getElementById("confirm-yes").addEventListener("click", async () => {
  if (!pending) return;
  try {
    await act("POST", `/dashboard/api/models/${pending.model}/promote`, {
      alias: "production", version: pending.version, expected_current: pending.current,
    });
    window.location.reload();
  } catch (error) {
    message.textContent = error.message;
    box.hidden = true;
  }
});
