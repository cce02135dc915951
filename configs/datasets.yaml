# The dataset a fresh clone's `wldm collect --suite <suite> --out <dir>` (seed 0, the paper's defaults) writes on
# this project's machine kind (x86-64, AMD EPYC family 25 model 1, AVX2; docs/data.md "Reproducing the data").
# `wldm report` marks every table made on other data; `wldm data verify DIR --expect HASH` checks a collection.
metaworld: c26db4306e81dc2e6fe30e77c8d22644d9fef50a498ee92fc45c30d114ce093f
kitchen: b976f79c922093e7a4fd8b014f514670d80cd9c5509930a46a9131aa8f626bab
