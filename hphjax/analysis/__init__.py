"""The analysis layer: what a model's flight says about it. The periodic hover orbit and its
Floquet multipliers (`orbit`, with the numpy front end `linearize`), the state-space models and
their identification from a flight (`sysid`: N4SID, on `sysid_data` for the records' checks,
detrending and Hankel matrices, `linalg` for the batched SVD and eigenvalues and
`sysid_metrics` for the simulated response and prediction error; `identification`;
`excitation` for a designed experiment), the modes of a state-space model (`stability`), the
verdict and cell status codes (`verdicts`), the figures of merit of a time response
(`summary`), hover performance (`performance`), the Sikorsky-prize mission (`mission`) and the
checks against closed forms (`verification`). Imports only the model and vehicle layers below
it."""
