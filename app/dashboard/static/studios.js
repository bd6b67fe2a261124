// Studios and keys. A new key is shown once, in the page, and never stored by the browser.
import { act } from "./dashboard.js";

const message = document.getElementById("action-message");
const report = (error) => { message.textContent = error.message; };

document.getElementById("new-studio").addEventListener("submit", async (event) => {
  event.preventDefault();
  try {
    await act("POST", "/dashboard/api/studios", { name: new FormData(event.target).get("name") });
    window.location.reload();
  } catch (error) { report(error); }
});

for (const form of document.querySelectorAll("form.issue")) {
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const data = new FormData(form);
    try {
      const key = await act("POST", `/dashboard/api/studios/${form.dataset.studio}/keys`,
        { name: data.get("name") || "", role: data.get("role") });
      document.getElementById("new-key-value").textContent = key.key;
      document.getElementById("new-key").hidden = false;
      message.textContent = `Issued ${key.role} key cl_${key.prefix}_… (reload to see it listed).`;
    } catch (error) { report(error); }
  });
}

for (const button of document.querySelectorAll("button.revoke")) {
  button.addEventListener("click", async () => {
    if (!window.confirm("Revoke this key? Clients using it are refused at once.")) return;
    try {
      await act("DELETE", `/dashboard/api/keys/${button.dataset.key}`);
      window.location.reload();
    } catch (error) { report(error); }
  });
}
