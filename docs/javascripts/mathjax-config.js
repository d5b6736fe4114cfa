// MathJax 3 for pymdownx.arithmatex (generic mode): typeset only its spans and blocks. The
// MathJax script itself is copied into the site from the django-static-mathjax package when
// the site is built (docs/hooks.py): no CDN is needed to read the pages.
window.MathJax = {
  tex: {
    inlineMath: [["\\(", "\\)"]],
    displayMath: [["\\[", "\\]"]],
    processEscapes: true,
    processEnvironments: true,
  },
  options: {
    ignoreHtmlClass: ".*|",
    processHtmlClass: "arithmatex",
  },
};
