// impactlab web interface: API access with the session's key, messages, formatting.
// The key lives in sessionStorage only (this tab, until it closes); it is sent as
// "Authorization: Bearer <key>" and never written to a cookie or into the page.
"use strict";

const KEY_NAME = "impactlab.apiKey";

const Lab = {
  key() { return sessionStorage.getItem(KEY_NAME) || ""; },
  setKey(value) {
    if (value) sessionStorage.setItem(KEY_NAME, value); else sessionStorage.removeItem(KEY_NAME);
    Lab.showKeyStatus();
  },
  showKeyStatus() {
    const status = document.getElementById("key-status");
    if (status) status.textContent = Lab.key() ? "key set for this session" : "no key: reading only";
  },
  authHeaders(extra) {
    const headers = Object.assign({}, extra || {});
    const key = Lab.key();
    if (key) headers["Authorization"] = "Bearer " + key;
    return headers;
  },
};

class ApiError extends Error {
  constructor(status, detail, method, path) {
    super(Lab.formatDetail(detail));
    this.status = status; this.detail = detail; this.method = method; this.path = path;
  }
}

Lab.formatDetail = function (detail) {
  if (detail == null) return "no detail";
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    return detail.map(function (issue) {
      const loc = (issue.loc || []).filter(function (p) { return p !== "body" && p !== "query" && p !== "path"; }).join(".");
      return (loc ? loc + ": " : "") + (issue.msg || JSON.stringify(issue));
    }).join("; ");
  }
  return JSON.stringify(detail);
};

Lab.errorText = function (err) {
  if (err instanceof ApiError) {
    const what = { 401: "Refused (401)", 403: "Forbidden (403)", 404: "Not found (404)",
                   409: "Conflict (409)", 413: "Too large (413)", 415: "Wrong type (415)",
                   422: "Invalid (422)", 503: "Unavailable (503)" }[err.status] || ("Error " + err.status);
    return what + ": " + err.message;
  }
  return "Error: " + (err && err.message ? err.message : String(err));
};

Lab.message = function (text, kind) {
  const box = document.getElementById("messages");
  const item = document.createElement("div");
  item.className = "message " + (kind || "error");
  const span = document.createElement("span");
  span.textContent = text;
  const close = document.createElement("button");
  close.type = "button"; close.textContent = "×"; close.setAttribute("aria-label", "Dismiss message");
  close.addEventListener("click", function () { item.remove(); });
  item.append(span, close);
  box.append(item);
  return item;
};
Lab.error = function (err) { console.error(err); return Lab.message(Lab.errorText(err), "error"); };
Lab.info = function (text) { return Lab.message(text, "info"); };

async function responseDetail(response) {
  const type = response.headers.get("content-type") || "";
  if (type.includes("json")) {
    try { const body = await response.json(); return body.detail !== undefined ? body.detail : body; }
    catch (e) { /* fall through */ }
  }
  const text = await response.text();
  return text || response.statusText;
}

// fetch() against the server with the session key; JSON in, JSON (or Response) out.
Lab.api = async function (path, options) {
  options = options || {};
  const method = options.method || "GET";
  const headers = Lab.authHeaders(options.headers);
  let body = options.body;
  if (options.json !== undefined) { headers["Content-Type"] = "application/json"; body = JSON.stringify(options.json); }
  let response;
  try { response = await fetch(path, { method: method, headers: headers, body: body, cache: "no-store" }); }
  catch (e) { throw new Error("the server did not answer (" + e.message + ")"); }
  if (!response.ok) throw new ApiError(response.status, await responseDetail(response), method, path);
  if (options.raw) return response;
  if (response.status === 204) return null;
  return response.json();
};

// An image from an endpoint that may need the key: fetched, shown through a blob URL.
Lab.image = async function (img, path) {
  const response = await Lab.api(path, { raw: true });
  const blob = await response.blob();
  const old = img.dataset.blobUrl;
  const url = URL.createObjectURL(blob);
  img.src = url; img.dataset.blobUrl = url;
  if (old) URL.revokeObjectURL(old);
  return response.headers;
};

// PUT a file as the raw body with upload progress (XMLHttpRequest reports it, fetch does not).
Lab.upload = function (path, file, contentType, onProgress) {
  return new Promise(function (resolve, reject) {
    const xhr = new XMLHttpRequest();
    xhr.open("PUT", path);
    const headers = Lab.authHeaders({ "Content-Type": contentType });
    Object.keys(headers).forEach(function (name) { xhr.setRequestHeader(name, headers[name]); });
    xhr.upload.addEventListener("progress", function (event) {
      if (event.lengthComputable) onProgress(event.loaded / event.total, event.loaded, event.total);
    });
    xhr.addEventListener("load", function () {
      let body = null;
      try { body = JSON.parse(xhr.responseText); } catch (e) { body = xhr.responseText; }
      if (xhr.status >= 200 && xhr.status < 300) resolve(body);
      else reject(new ApiError(xhr.status, body && body.detail !== undefined ? body.detail : body, "PUT", path));
    });
    xhr.addEventListener("error", function () { reject(new Error("the upload was interrupted")); });
    xhr.send(file);
  });
};

// Poll a job until it succeeds or fails; onUpdate(job) on every answer.
Lab.waitJob = async function (jobId, onUpdate, intervalMs) {
  intervalMs = intervalMs || 300;
  for (;;) {
    const job = await Lab.api("/api/v1/jobs/" + jobId);
    if (onUpdate) onUpdate(job);
    if (job.status === "succeeded") return job;
    if (job.status === "failed") throw new Error(job.kind + " job " + jobId + " failed: " + (job.error || "no reason given"));
    await new Promise(function (r) { setTimeout(r, intervalMs); });
  }
};

// Numbers: value with its error to the error's two significant digits.
Lab.decimals = function (err) {
  if (!(err > 0) || !isFinite(err)) return null;
  return Math.max(0, 1 - Math.floor(Math.log10(err)));
};
// JSON says null for inf and NaN and flags it: {"d1_cm": null, "nonfinite": {"d1_cm": "inf"}}.
Lab.value = function (object, key) {
  if (!object) return undefined;
  const value = object[key];
  const flag = value === null ? (object.nonfinite || {})[key] : undefined;
  if (flag === "inf") return Infinity;
  if (flag === "-inf") return -Infinity;
  if (flag === "nan") return NaN;
  return value;
};
Lab.num = function (value, digits) {
  if (value === Infinity) return "∞";
  if (value === -Infinity) return "−∞";
  if (value === null || value === undefined || (typeof value === "number" && !isFinite(value))) return "–";
  if (typeof value !== "number") return String(value);
  if (value !== 0 && (Math.abs(value) >= 1e6 || Math.abs(value) < 1e-3)) return value.toExponential(digits === undefined ? 3 : digits);
  return String(Number(value.toPrecision(digits === undefined ? 5 : digits)));
};
Lab.withErr = function (value, err) {
  if (value === null || value === undefined) return "–";
  if (typeof value === "number" && !isFinite(value)) return Lab.num(value);
  const d = Lab.decimals(err);
  if (d === null || d > 12) return Lab.num(value);
  return value.toFixed(d) + " ± " + err.toFixed(d);
};
// A verdict {status: ok|warning|failed, reasons: [{code, severity, message}]} as a short text.
Lab.verdict = function (status, reasons) {
  if (!status) return "";
  const messages = (reasons || []).map(function (r) { return typeof r === "string" ? r : r.message; }).filter(Boolean);
  return status + (messages.length ? ": " + messages.join("; ") : "");
};
Lab.date = function (iso) { return iso ? iso.replace("T", " ").slice(0, 19) : "–"; };

Lab.el = function (tag, attrs, children) {
  const node = document.createElement(tag);
  Object.entries(attrs || {}).forEach(function ([name, value]) {
    if (value === null || value === undefined || value === false) return;
    if (name === "text") node.textContent = value;
    else if (name === "dataset") Object.assign(node.dataset, value);
    else node.setAttribute(name, value === true ? "" : value);
  });
  (children || []).forEach(function (child) { node.append(child); });
  return node;
};

document.addEventListener("DOMContentLoaded", function () {
  Lab.showKeyStatus();
  const form = document.getElementById("key-form");
  const input = document.getElementById("api-key");
  form.addEventListener("submit", function (event) {
    event.preventDefault();
    const value = input.value.trim();
    input.value = "";  // the key is not left in the page
    if (!value) { Lab.message("Type a key first (impactlab keys create --scope write).", "error"); return; }
    Lab.setKey(value);
    Lab.info("Key stored for this browser session.");
  });
  document.getElementById("key-forget").addEventListener("click", function () {
    Lab.setKey(""); Lab.info("Key forgotten.");
  });
});
// Download links (a[data-download]) on a server that needs a key for reads: a plain
// link cannot send the key, so the file is fetched with it and handed over as a blob.
document.addEventListener("click", async function (event) {
  const link = event.target.closest ? event.target.closest("a[data-download]") : null;
  if (!link || !Lab.key() || document.body.dataset.requireKeyForReads !== "true") return;
  event.preventDefault();
  try {
    const response = await Lab.api(link.getAttribute("href"), { raw: true });
    const disposition = response.headers.get("content-disposition") || "";
    const named = /filename="?([^";]+)"?/.exec(disposition);
    const url = URL.createObjectURL(await response.blob());
    const save = Lab.el("a", { href: url, download: named ? named[1] : link.dataset.download });
    document.body.append(save); save.click(); save.remove();
    setTimeout(function () { URL.revokeObjectURL(url); }, 60000);
  } catch (err) { Lab.error(err); }
});
window.addEventListener("unhandledrejection", function (event) { Lab.error(event.reason); });
