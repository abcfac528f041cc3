format: jb-book
root: book/intro
chapters:
  - file: book/simulator
  - file: book/real_rig
