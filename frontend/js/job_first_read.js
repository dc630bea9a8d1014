// The results page's first read (the job, with its result once it succeeded), sent as soon as
// this small module and api.js have loaded: job.html runs it async, ahead of job.js, whose
// imports take longer to arrive. job.js takes the answer from here (the same module instance).

import { api } from "./api.js";

export const jobId = decodeURIComponent(window.location.pathname.split("/").filter(Boolean).pop() || "");

/** GET /api/jobs/{id}?include=result, sent once at load. */
export const firstRead = api(`/api/jobs/${jobId}?include=result`);
firstRead.catch(() => {});   // job.js reports a failure (an unanswered promise is no error here)
