## rosdoc2's configuration of this package (package.xml exports it): the Sphinx project is
## docs/ (docs/conf.py: MyST, autodoc, the RTD theme), whose api/ pages already document
## every module, so rosdoc2's own sphinx-apidoc pass adds nothing. `make docs` builds the
## same project without rosdoc2.
type: 'rosdoc2 config'
version: 1

---

settings:
    generate_package_index: false
    always_run_doxygen: false
    always_run_sphinx_apidoc: false
builders:
    - sphinx: {
        name: 'ismc_controller',
        sphinx_sourcedir: '.',
        output_dir: ''
    }
