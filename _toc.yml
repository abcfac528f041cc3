format: jb-book
root: book/intro
chapters:
  - file: book/notebooks/summary
  - file: book/specification
  - file: book/simulator
  - file: book/notebooks/fig1_rig_and_images
  - file: book/notebooks/fig2_forward_model
    sections:
      - file: book/notebooks/models_compared
  - file: book/notebooks/fig3_gradient_vs_bbo
  - file: book/notebooks/fig4_ik_and_solutions
  - file: book/notebooks/fig5_pareto_front
  - file: book/notebooks/fig6_table1_robot_experiment
    sections:
      - file: book/notebooks/method_or_model
      - file: book/notebooks/table1_continued
  - file: book/notebooks/beyond_the_paper
  - file: book/real_rig
