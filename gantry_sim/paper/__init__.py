"""The paper: its case studies as data (:mod:`.case_studies`, ``data/``), the studies beyond
it (:mod:`.studies`) and the reproductions (:mod:`.reproduce`)."""
