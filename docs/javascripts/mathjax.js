// MathJax 3 for the formulas pymdownx.arithmatex (generic mode) leaves as \( \) and \[ \] in
// <span class="arithmatex"> / <div class="arithmatex">: only those elements are typeset.
window.MathJax = {
  tex: {inlineMath: [["\\(", "\\)"]], displayMath: [["\\[", "\\]"]], processEscapes: true, processEnvironments: true},
  options: {ignoreHtmlClass: ".*|", processHtmlClass: "arithmatex"}
};
