"""The studies of fingersim, installed as :mod:`fingersim.studies`.

Each module is a thin script over the library with
``main(out_dir, fmu_dir="fmu", **options) -> fingersim.runner.StudyResult``;
:func:`fingersim.runner.run_study` runs one into its results folder
(``fingersim study NAME``).
"""
