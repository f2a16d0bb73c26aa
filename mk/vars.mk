# Checks of user variables, done by Make before any recipe runs a shell. Recipes never paste a
# user variable into a shell string: the variables are exported and recipes read "$$NAME".
# Values given on the command line or in the environment are recursive in Make, so that a
# "$(shell ...)" inside one would run when it is referenced: take each user variable literally.
literal = $(if $(filter command line environment,$(origin $(1))),$(eval override $(1) := \
  $$(value $(1))))
$(foreach v,PROFILE SEED EPISODES CALIBRATION ID FROM REPLACE JOBS,$(call literal,$(v)))

empty :=
space := $(empty) $(empty)
comma := ,
_word_chars := a b c d e f g h i j k l m n o p q r s t u v w x y z \
  A B C D E F G H I J K L M N O P Q R S T U V W X Y Z 0 1 2 3 4 5 6 7 8 9 _ - .
_path_chars := $(_word_chars) / + @ ~ =
# $(call _drop,TEXT,CHARS): TEXT without any of CHARS (what is left is not allowed)
_drop = $(if $(2),$(call _drop,$(subst $(firstword $(2)),,$(1)),$(wordlist 2,$(words $(2)),$(2))),$(1))
_visible = $(subst $(space),?,$(1))
# $(call check_word,NAME,VALUE): letters, digits, _ - . only (ids, seeds); else one line, exit 2
check_word = $(if $(call _drop,$(call _visible,$(2)),$(_word_chars)),$(error $(1)=$(2): \
  expected letters, digits, '_', '-' or '.' only))
# $(call check_path,NAME,VALUE): a path without spaces, quotes or shell characters
check_path = $(if $(call _drop,$(call _visible,$(2)),$(_path_chars)),$(error $(1)=$(2): \
  expected a path of letters, digits and _ - . / + @ ~ = only))
# Notices (stages skipped, and why) are kept as one word each: $(call notice,TEXT)
notice = $(subst $(space),^,$(strip $(1)))
notice_text = $(subst ^,$(space),$(1))
# $(call shell_quote,TEXT): TEXT as one single-quoted shell word
shell_quote = '$(subst ','\'',$(1))'

export PROFILE SEED

define newline


endef
