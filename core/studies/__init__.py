"""The paper's studies: the catalogue with each study's claims as data (`catalog`), the claim
statistics (`claims`), the full-information reference that says a study's question can be asked
(`reference`), the variants a study runs under (`variants`) and the robustness table
(`robustness`).

The top layer of core: may import everything else in core."""
