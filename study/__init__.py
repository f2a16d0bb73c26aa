"""The study contract: what the pipeline and the analysis agree on, below both.

- :mod:`study.errors`: the one user-error type (one line on stderr, exit code 2);
- :mod:`study.atomic`: atomic file and folder writes;
- :mod:`study.ids`: the one id rule of participants and episodes (safe single path parts);
- :mod:`study.vocabulary`: the mapping names (one spelling, with accepted aliases), tasks,
  attempts, outcomes and Likert questions of the paper's study;
- :mod:`study.schema`: the participant folder's files and their validation rules;
- :mod:`study.folders`: reading and writing participant folders.

This package imports neither :mod:`pipeline` nor :mod:`analysis` (a test walks the imports):
the simulation writes participant folders through it, the analysis reads them through it.
"""
